"""affmotion: smooth, low-distortion affine spline motions through keyframes.

An implementation of Hyun, Jüttler and Kim, "Minimizing the Distortion of
Affine Spline Motions" (2002): interpolate affine keyframes by a C2 B-spline
motion, refine it by knot insertion and degree elevation, and minimise
rigidity and energy objectives while every keyframe stays interpolated.
"""

from . import baselines, measures
from ._version import __version__
from .comparison import Comparison, compare
from .errors import AffmotionError, ComputationError, FileFormatError, InputError
from .interpolation import interpolate
from .keyframes import Keyframes
from .motion import AffineSplineMotion, Motion
from .objectives import Energy, Objective, Rigidity, rigidity_lower_bound
from .optimization import OptimizationResult, optimize
from .parameterization import parameterize
from .refinement import DistortionResult, Stage, minimize_distortion
from .rigid import rigidify
from .shapes import Shape
from .sweep import NurbsCurve, SweepSurface

__all__ = [
    "AffineSplineMotion",
    "AffmotionError",
    "Comparison",
    "ComputationError",
    "DistortionResult",
    "Energy",
    "FileFormatError",
    "InputError",
    "Keyframes",
    "Motion",
    "NurbsCurve",
    "Objective",
    "OptimizationResult",
    "Rigidity",
    "Shape",
    "Stage",
    "SweepSurface",
    "__version__",
    "baselines",
    "compare",
    "interpolate",
    "measures",
    "minimize_distortion",
    "optimize",
    "parameterize",
    "rigidify",
    "rigidity_lower_bound",
]
