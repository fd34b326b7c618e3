"""Blender UI of Motion LDS: scene properties (properties.py) and the sidebar panel (panel.py)."""

from . import panel, properties  # noqa: F401  (registered by the package __init__ in order)
