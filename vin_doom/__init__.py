"""vin-doom: floor plans to ViZDoom navigation scenarios (the VIN environment of
"Fast Transfer Navigation for Autonomous Robots") and the agents trained in them."""

__version__ = "0.1.0"
