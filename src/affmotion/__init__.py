"""affmotion: smooth, low-distortion affine spline motions through keyframes.

An implementation of Hyun, Jüttler and Kim, "Minimizing the Distortion of
Affine Spline Motions" (2002): interpolate affine keyframes by a C2 B-spline
motion, refine it by knot insertion and degree elevation, and minimise
rigidity and energy objectives while every keyframe stays interpolated.
"""

from . import baselines, batch, measures
from ._version import __version__
from .comparison import Comparison, compare
from .editing import EditSession
from .energy import Energy
from .errors import AffmotionError, ComputationError, FileFormatError, InputError
from .fitting import FitResult, fit, fit_markers, markers_body
from .interpolation import interpolate
from .keyframes import Keyframes
from .motion import AffineSplineMotion, Motion
from .objectives import Objective
from .optimization import Iteration, OptimizationResult, optimize
from .parameterization import parameterize
from .pipeline import DistortionResult, NewtonProgress, Stage, minimize_distortion
from .problem import ReducedProblem
from .rigid import rigidify
from .rigidity import Rigidity, rigidity_lower_bound
from .shapes import Shape
from .smoothness import Smoothness
from .sweep import NurbsCurve, SweepSurface

__all__ = [
    "AffineSplineMotion",
    "AffmotionError",
    "Comparison",
    "ComputationError",
    "DistortionResult",
    "EditSession",
    "Energy",
    "FileFormatError",
    "FitResult",
    "InputError",
    "Iteration",
    "Keyframes",
    "Motion",
    "NewtonProgress",
    "NurbsCurve",
    "Objective",
    "OptimizationResult",
    "ReducedProblem",
    "Rigidity",
    "Shape",
    "Smoothness",
    "Stage",
    "SweepSurface",
    "__version__",
    "baselines",
    "batch",
    "compare",
    "fit",
    "fit_markers",
    "interpolate",
    "markers_body",
    "measures",
    "minimize_distortion",
    "optimize",
    "parameterize",
    "rigidify",
    "rigidity_lower_bound",
]
