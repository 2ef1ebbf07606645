"""Metric Coarsen: a Blender 4.2+ extension around the metriccoarsen core.

Blender's own Decimate (Collapse) triangulates and wrecks quads and UVs; this
operator coarsens the active mesh while keeping quads, borders, sharp edges,
seams, UVs, vertex groups and materials. The core (numpy + scipy) and scipy
come as wheels inside the extension; numpy is Blender's own.
"""

from . import operators, panels, properties

_modules = (properties, operators, panels)


def register():
    # fail loudly: an exception here is shown by Blender when enabling the add-on
    for m in _modules:
        m.register()


def unregister():
    for m in reversed(_modules):
        m.unregister()
