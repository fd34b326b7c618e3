"""Blender UI of Motion LDS: scene properties (properties.py, generate_properties.py), the sidebar panel
(panel.py) and its Generate section (generate_panel.py)."""

from . import generate_panel, generate_properties, panel, properties  # noqa: F401  (registered by the package __init__ in order)
