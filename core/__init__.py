"""Motion LDS numerical core: DTW, input signals, subspace identification, metrics.

Pure numpy + scipy. Never imports bpy or mathutils, so it runs and is tested
without Blender: ``from core import dtw, sysid`` with the repository root on
``sys.path``, or ``from motion_lds.core import ...`` inside Blender.
"""
