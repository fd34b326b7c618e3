"""Motion LDS: identify linear dynamical systems from groups of motion clips (Blender extension)."""


def register():
    pass


def unregister():
    pass
