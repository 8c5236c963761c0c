"""``python -m vin_doom``: the ``vin`` command line."""

from vin_doom.cli import app

app(prog_name="vin")
