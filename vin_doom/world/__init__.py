"""The world model of a plan: the navigation grid, wall geometry, goal and start placement, the
geodesic oracle and the map from above (no gym, ViZDoom or omgifol).
"""
