"""Between Blender data and the core, used by the operators: action I/O (action_io.py), the scene bridge that
gathers a motion group and writes results (bridge.py) and the comparison-sheet renderer (sheet.py)."""
