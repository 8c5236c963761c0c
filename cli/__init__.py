"""The ``vin`` command line: a module per command, each parsing options, calling the library
and printing what it returns. `common` holds what they share; `settings` makes options from
the library's settings dataclasses. No command module imports torch or ViZDoom at import
time, so ``vin --help`` stays fast.
"""

from __future__ import annotations

import typer

from . import plans
from .build_wads import build_wads
from .eval import eval_command
from .export import export
from .inspect import inspect
from .play import play
from .train import train

app = typer.Typer(
    help="vin-doom: floor plans to ViZDoom navigation scenarios, and agents that learn them.",
    no_args_is_help=True,
    add_completion=False,
)
app.add_typer(plans.app, name="plans")
app.command("build-wads")(build_wads)
app.command("inspect")(inspect)
app.command("export")(export)
app.command("play")(play)
app.command("train")(train)
app.command("eval")(eval_command)

if __name__ == "__main__":
    app()
