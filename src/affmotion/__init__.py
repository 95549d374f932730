"""affmotion: smooth, low-distortion affine spline motions through keyframes.

An implementation of Hyun, Jüttler and Kim, "Minimizing the Distortion of
Affine Spline Motions" (2002): interpolate affine keyframes by a C2 B-spline
motion, refine it by knot insertion and degree elevation, and minimise
rigidity and energy objectives while every keyframe stays interpolated.
"""

import importlib
from typing import Any

from ._version import __version__
from .energy import Energy
from .errors import AffmotionError, ComputationError, FileFormatError, InputError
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

# Loaded on first use: these pull in scipy.interpolate, Dask or the command line, which
# `affmotion --help` and a plain optimisation do not need (half a second of a cold start).
_LAZY = {
    "baselines": (".baselines", None),
    "batch": (".batch", None),
    "measures": (".measures", None),
    "Comparison": (".comparison", "Comparison"),
    "compare": (".comparison", "compare"),
    "EditSession": (".editing", "EditSession"),
    "FitResult": (".fitting", "FitResult"),
    "fit": (".fitting", "fit"),
    "fit_markers": (".fitting", "fit_markers"),
    "markers_body": (".fitting", "markers_body"),
}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    module_name, attribute = _LAZY[name]
    module = importlib.import_module(module_name, __name__)
    value = module if attribute is None else getattr(module, attribute)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
