"""A whole mocap library on Dask distributed: one task per group, the numpy core only (no Blender).

Modules: :mod:`.layout` (groups from a folder or a manifest), :mod:`.group_task` (one group on a
worker: read, identify, publish atomically), :mod:`.index` (library.json/csv/svg),
:mod:`.runner` (the cluster, resuming, faults) and :mod:`.progress` (the progress bar).
Not part of the Blender extension: nothing here is imported by it.
"""
