"""The plan sets of the paper: apartments of 1 to 4 bedrooms, and each set's test scene."""

from __future__ import annotations

#: The bedroom sets, as scene-name prefixes (``1bed-01`` ... ``4bed-20``).
SETS = ("1bed", "2bed", "3bed", "4bed")
#: The canonical test scene of each set (the paper tests on one maze per set); a built
#: wads folder aliases each set's name to it (``1bed`` -> ``1bed-01``).
CANONICAL_SCENES = {name: f"{name}-01" for name in SETS}
#: The scene an env, a training run or a recording uses when none is named.
DEFAULT_SCENE = "1bed"
