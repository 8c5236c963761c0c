"""Floor plans: the plan mask every reader produces, the image and ASCII readers, and the plan
generator (no gym, ViZDoom or omgifol).
"""
