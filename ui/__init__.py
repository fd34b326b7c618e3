"""Blender UI of Motion LDS: the sidebar panel (panel.py) and its Generate section (generate_panel.py); the
properties they draw are the scene data model in props/."""

from . import generate_panel, panel  # noqa: F401  (registered by the package __init__ in order)
