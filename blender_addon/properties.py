"""The coarsening options: scene-level defaults shown in the sidebar panel, and
the same declarations inherited by the operator for its redo panel."""

import math

import bpy
from bpy.props import BoolProperty, FloatProperty, IntProperty


class CoarsenOptions:
    """The coarsening options, declared once: the scene settings (sidebar panel)
    and the operator (redo panel) both inherit them."""

    ratio: FloatProperty(name="Ratio", description="Fraction of faces kept", default=0.5,
                         min=0.001, max=1.0, subtype="FACTOR")
    geom_tol: FloatProperty(name="Geometric Tolerance",
                            description="Allowed shape error, as a fraction of the bounding-box diagonal",
                            default=0.001, min=0.0, max=0.1, precision=4)
    preserve_borders: BoolProperty(name="Preserve Borders", default=True)
    preserve_sharp: BoolProperty(name="Preserve Sharp Edges",
                                 description="Keep sharp-marked edges, seams and edges above the feature angle",
                                 default=True)
    feature_angle: FloatProperty(name="Feature Angle", default=math.radians(60.0), min=0.0,
                                 max=math.pi, subtype="ANGLE")
    smooth_iter: IntProperty(name="Smoothing", description="Smoothing passes", default=1, min=0, max=20)
    keep_quads: BoolProperty(name="Keep Quads", default=True)


#: the option names, in display order
OPTION_NAMES = tuple(CoarsenOptions.__annotations__)


class MetricCoarsenSettings(CoarsenOptions, bpy.types.PropertyGroup):
    pass


def register():
    bpy.utils.register_class(MetricCoarsenSettings)
    bpy.types.Scene.metric_coarsen = bpy.props.PointerProperty(type=MetricCoarsenSettings)


def unregister():
    del bpy.types.Scene.metric_coarsen
    bpy.utils.unregister_class(MetricCoarsenSettings)
