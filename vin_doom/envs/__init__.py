"""The runtime: scene lookup (never builds), the Gymnasium env, scene sets, wrappers, the
vector env, rendering and episode recording.
"""
