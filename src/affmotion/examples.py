"""Built-in examples in the spirit of the paper's experiments (FIG. 1–7).

The paper prints pictures, not numbers, so the keyframes here are made up to
match what its text says of each figure: two orthogonal keyframes (FIG. 1),
two general ones (FIG. 2), four general affine keyframes in the plane (FIG. 3)
and in space without shear (FIG. 4), a cube whose origin follows a cubic
(FIG. 5), and abruptly changing motions (FIG. 6, 7).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from .errors import InputError
from .model.keyframes import Keyframes
from .model.shapes import Shape
from .objectives.base import Objective
from .objectives.rigidity import Rigidity

__all__ = ["Example", "get", "names"]


@dataclass(frozen=True)
class Example:
    """A built-in problem.

    Attributes
    ----------
    name : str
        ``"fig1"`` … ``"fig7"``.
    title : str
        One line saying what it shows.
    keyframes : Keyframes
    objective : Objective
        The objective the paper minimises for this figure.
    options : Mapping
        Keyword arguments for :func:`~affmotion.minimize_distortion`.
    claim : str
        What the paper reports for the figure.
    shape : Shape
        The object drawn in figures.
    """

    name: str
    title: str
    keyframes: Keyframes
    objective: Objective
    options: Mapping[str, Any] = field(default_factory=dict)
    claim: str = ""
    shape: Shape | None = None


def _rot2(angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s], [s, c]])


def _fig1() -> Example:
    keys = Keyframes(linear=[np.eye(2), _rot2(np.pi / 2)], translation=[[0.0, 0.0], [3.0, 1.0]], times=[0.0, 1.0])
    return Example(
        "fig1",
        "two orthogonal keyframes of a letter K (2D), Bézier motions minimising R",
        keys,
        Rigidity(order=1),
        MappingProxyType({"degree": 3}),
        "the cubic motion is very close to rigid: inner products of the unit axes almost 0 or 1",
        Shape.primitive("letter_k"),
    )


def _fig2() -> Example:
    first = np.array([[1.0, 0.6], [0.0, 0.8]])  # not orthogonal
    second = _rot2(1.2) @ np.diag([1.4, 0.7])
    keys = Keyframes(linear=[first, second], translation=[[0.0, 0.0], [3.0, 0.5]], times=[0.0, 1.0])
    return Example(
        "fig2",
        "two general keyframes, the first non-orthogonal (2D), Bézier motions minimising R*",
        keys,
        Rigidity(order=2),
        MappingProxyType({"degree": 3}),
        "cubic: the inner products change almost linearly, i.e. almost optimally",
        Shape.primitive("letter_k"),
    )


def _fig3() -> Example:
    linear = [
        np.eye(2),
        _rot2(0.8) @ np.array([[1.4, 0.3], [0.0, 0.8]]),
        _rot2(1.9) @ np.array([[0.7, -0.2], [0.1, 1.3]]),
        _rot2(3.0) @ np.array([[1.2, 0.4], [0.0, 0.9]]),
    ]
    keys = Keyframes(linear=linear, translation=[[0, 0], [3, 1], [5, -1], [8, 0]])
    return Example(
        "fig3",
        "four general affine keyframes of eight ellipses (2D), one knot per interval, R*",
        keys,
        Rigidity(order=2),
        MappingProxyType({"knots_per_interval": 1, "times": "uniform"}),
        "non-uniform (adaptive) knots: about 10 % lower rigidity than uniform ones",
        Shape.primitive("ellipses"),
    )


def _fig4() -> Example:
    rotations = Rotation.from_rotvec([[0, 0, 0], [0.5, 0.3, 0.2], [1.0, -0.4, 0.8], [1.4, 0.2, 1.6]]).as_matrix()
    stretches = [np.diag(s) for s in ([1, 1, 1], [1.5, 0.8, 1], [0.7, 1.2, 1.4], [1.1, 0.9, 0.6])]
    keys = Keyframes(
        linear=[r @ s for r, s in zip(rotations, stretches)], translation=[[0, 0, 0], [2, 1, 0], [4, 0, 1], [6, 1, 1]]
    )
    return Example(
        "fig4",
        "an ellipsoid, four keyframes without shear (3D), one knot per interval, R*",
        keys,
        Rigidity(order=2),
        MappingProxyType({"knots_per_interval": 1, "times": "uniform"}),
        "test vectors stay nearly orthogonal; adaptive knots about 10 % better than uniform",
        Shape.primitive("ellipsoid", radii=(0.8, 0.5, 0.3)),
    )


def _fig5() -> Example:
    s = np.linspace(0.0, 1.0, 5)
    origin = np.stack([4 * s, 3 * s**2 - 2 * s**3, 2 * s**3], axis=1)  # a cubic trajectory
    rotations = Rotation.from_rotvec(np.outer(s, [0.4, 0.9, 1.6])).as_matrix()
    keys = Keyframes(linear=rotations, translation=origin)
    corners = np.array(np.meshgrid([0.0, 1.0], [0.0, 1.0], [0.0, 1.0], indexing="ij")).reshape(3, -1).T[1:]
    return Example(
        "fig5",
        "a cube whose origin follows a cubic (3D): rigidity alone, then with the energy of seven corners",
        keys,
        Rigidity(order=2),
        MappingProxyType({"knots_per_interval": 1, "energy": (0.001, 0.01, 0.1), "energy_points": corners}),
        "adding the energy smooths the corners' trajectories while the rigidity is about kept",
        Shape.primitive("cube"),
    )


def _fig6() -> Example:
    angles = [0.0, 0.3, 2.6, 2.8, 3.1]
    translation = [[0, 0], [0.5, 0.1], [6, 3], [6.3, 3.2], [6.5, 3.8]]
    linear = [_rot2(a) @ np.diag([1.0, 1.0 + 0.1 * i]) for i, a in enumerate(angles)]
    keys = Keyframes(linear=linear, translation=translation)
    return Example(
        "fig6",
        "an abruptly changing planar motion: long and short steps mixed, centripetal parameters",
        keys,
        Rigidity(order=2),
        MappingProxyType({"knots_per_interval": 1, "times": "centripetal"}),
        "uniform parameters give loops or overshoot; centripetal ones do not",
        Shape.primitive("arrow"),
    )


def _fig7() -> Example:
    rotations = Rotation.from_rotvec(
        [[0, 0, 0], [0.1, 0, 0.2], [1.2, 0.9, 2.0], [1.3, 1.0, 2.1], [1.3, 1.0, 2.6]]
    ).as_matrix()
    translation = [[0, 0, 0], [0.4, 0.1, 0], [5, 3, 2], [5.2, 3.3, 2.1], [5.4, 3.5, 2.9]]
    keys = Keyframes(linear=rotations, translation=translation)
    return Example(
        "fig7",
        "an abruptly changing spatial motion of rigid keyframes, centripetal parameters",
        keys,
        Rigidity(order=2),
        MappingProxyType({"knots_per_interval": 1, "times": "centripetal"}),
        "uniform parameters give loops or overshoot; centripetal ones do not",
        Shape.primitive("tetrahedron"),
    )


_BUILDERS = {"fig1": _fig1, "fig2": _fig2, "fig3": _fig3, "fig4": _fig4, "fig5": _fig5, "fig6": _fig6, "fig7": _fig7}


def names() -> tuple[str, ...]:
    """The names of the built-in examples, in order."""
    return tuple(_BUILDERS)


def get(name: str) -> Example:
    """The built-in example of that name.

    Raises
    ------
    InputError
        For an unknown name; the message lists the known ones.

    Examples
    --------
    >>> from affmotion import examples
    >>> ex = examples.get("fig3")
    >>> len(ex.keyframes), ex.keyframes.dim
    (4, 2)
    """
    if name not in _BUILDERS:
        raise InputError(f"Unknown example {name!r}; the built-in ones are {', '.join(_BUILDERS)}.")
    return _BUILDERS[name]()
