"""The plans and scenes that ship with vin-doom: ``plans`` and ``wads`` beside this file.

In a checkout they are links to the repository's top-level ``plans/`` and ``wads/``; a
wheel carries the files themselves as package data, so an installed vin-doom finds its
80 scenes from any folder, and both cases are the same lookup.
"""

from __future__ import annotations

from pathlib import Path

SHIPPED_WADS = Path(__file__).resolve().parent / "wads"
SHIPPED_PLANS = Path(__file__).resolve().parent / "plans"
