"""The scene data model of Motion LDS: the properties the panels draw, operators and adapters read and write
(properties.py: the group, the options of core.options and the results; generate_properties.py: Generate's)."""

from . import generate_properties, properties  # noqa: F401  (registered by the package __init__ in order)
