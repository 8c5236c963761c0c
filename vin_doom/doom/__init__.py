"""Doom formats and the engine: WADs written with omgifol, the scenario files (.cfg and .json),
and the ViZDoom process launcher.
"""
