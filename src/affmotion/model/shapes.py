"""Shapes: the objects a motion carries, drawn in plots and used as test points.

A :class:`Shape` is either a set of polylines in the plane or a triangle mesh
in space. Built-in primitives echo the paper's figures: a block letter K
(FIG. 1), a ring of eight ellipses (FIG. 3), an ellipsoid (FIG. 4) and a cube
(FIG. 5). Every primitive is centred at the origin, about unit size, so that
the linear part of a keyframe acts about the object's centre.

For sweeps and exports a shape gives a triangle mesh (:meth:`Shape.mesh`:
flat strips along the polylines of a planar shape), the curves its sweep
surfaces sweep (:meth:`Shape.curves`: every polyline) and the points whose exact trajectories a ``.3dm``
file holds (:meth:`Shape.trajectory_points`).

A shape can be written to and read from a JSON object (:meth:`Shape.to_dict`,
:meth:`Shape.from_dict`) in one of three forms::

    {"polylines": [[[x, y], ...], ...]}
    {"vertices": [[x, y, z], ...], "triangles": [[i, j, k], ...]}
    {"primitive": NAME, PARAMETER: VALUE, ...}
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from functools import partial
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import (
    Where,
    check_array,
    check_choice,
    check_indices,
    check_mapping,
    check_number,
    check_positive_int,
    describe,
    did_you_mean,
)
from ..errors import InputError
from .sweep import NurbsCurve

__all__ = ["Shape"]


# --- checks, each naming its field: "`polylines[2]`" or "shape.polylines[2]" ---------


def _points(value: Any, where: Where, d: int, minimum: int) -> np.ndarray:
    return check_array(value, where, shape=(f"N>={minimum}", d), what="coordinates")


def _check_polylines(value: Any, where: Where) -> tuple[np.ndarray, ...]:
    """Polylines, each an array (N, 2) with N >= 2; at least one."""
    if isinstance(value, np.ndarray) and value.ndim == 3:
        value = list(value)
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Iterable):
        raise where.error("a list of polylines, each of shape (N, 2)", describe(value))
    lines = tuple(_points(line, where[k], 2, 2) for k, line in enumerate(value))
    if not lines:
        raise where.error("at least one polyline", "none")
    return lines


def _check_triangles(value: Any, where: Where, count: int) -> np.ndarray:
    """Triangles (F, 3) of indices into ``count`` vertices, three distinct ones each."""
    tri = check_indices(value, where, count=count, shape=("F>=1", 3))
    repeated = np.flatnonzero((tri[:, 0] == tri[:, 1]) | (tri[:, 1] == tri[:, 2]) | (tri[:, 0] == tri[:, 2]))
    if repeated.size:
        k = int(repeated[0])
        raise where.error("three distinct corners per triangle", f"{tri[k].tolist()} at row {k}")
    return tri


# --- geometry of the primitives ----------------------------------------------------------


def _polyline_curve(line: np.ndarray, what: str) -> NurbsCurve:
    """A polyline (N, 2) as a degree-1 B-spline curve in chord length, repeated points dropped."""
    steps = np.linalg.norm(np.diff(line, axis=0), axis=1)
    line = line[np.r_[True, steps > 0]]
    if line.shape[0] < 2:
        raise InputError(f"{what} has fewer than two distinct points.")
    s = np.r_[0.0, np.cumsum(steps[steps > 0])]
    return NurbsCurve(line, None, np.r_[s[0], s, s[-1]], 1)


def _closed(points: np.ndarray) -> np.ndarray:
    return np.vstack([points, points[:1]])


def _ellipse_points(radii: ArrayLike, resolution: int) -> np.ndarray:
    angle = 2 * np.pi * np.arange(resolution) / resolution
    return np.stack([np.cos(angle), np.sin(angle)], axis=1) * np.asarray(radii, dtype=float)


# A block letter K, counter-clockwise, 1 high and 0.84 wide, arms about as thick as the bar.
_LETTER_K = np.array(
    [
        [0.0, 0.0], [0.22, 0.0], [0.22, 0.32], [0.56, 0.0], [0.84, 0.0], [0.352, 0.459],
        [0.84, 1.0], [0.58, 1.0], [0.22, 0.6], [0.22, 1.0], [0.0, 1.0],
    ]
)  # fmt: skip

_ARROW = np.array([[-0.5, -0.09], [0.15, -0.09], [0.15, -0.25], [0.5, 0.0], [0.15, 0.25], [0.15, 0.09], [-0.5, 0.09]])


def _square(size: float) -> tuple[np.ndarray, ...]:
    h = size / 2
    return (_closed(np.array([[-h, -h], [h, -h], [h, h], [-h, h]])),)


def _circle(radius: float, resolution: int) -> tuple[np.ndarray, ...]:
    return (_closed(_ellipse_points([radius, radius], resolution)),)


def _ellipse(radii: list[float], resolution: int) -> tuple[np.ndarray, ...]:
    return (_closed(_ellipse_points(radii, resolution)),)


def _letter_k(size: float) -> tuple[np.ndarray, ...]:
    centre = (_LETTER_K.min(axis=0) + _LETTER_K.max(axis=0)) / 2
    return (_closed((_LETTER_K - centre) * size),)


def _ellipses(count: int, radius: float, radii: list[float], resolution: int) -> tuple[np.ndarray, ...]:
    base = _ellipse_points(radii, resolution)
    lines = []
    for k in range(count):
        a = 2 * np.pi * k / count
        c, s = np.cos(a), np.sin(a)
        rot = np.array([[c, -s], [s, c]])  # the major axis points away from the centre
        lines.append(_closed(base @ rot.T + radius * np.array([c, s])))
    return tuple(lines)


def _arrow(length: float) -> tuple[np.ndarray, ...]:
    return (_closed(_ARROW * length),)


def _orient_outward(vertices: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Flip triangles of a convex mesh around the origin so their normals point outwards."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    inward = np.einsum("fi,fi->f", np.cross(b - a, c - a), a + b + c) < 0
    out = triangles.copy()
    out[inward, 1], out[inward, 2] = triangles[inward, 2], triangles[inward, 1]
    return out


def _box(sizes: list[float]) -> tuple[np.ndarray, np.ndarray]:
    bits = (np.arange(8)[:, None] >> np.arange(3)) & 1  # vertex i has bit k set <=> coordinate k is +
    vertices = (bits - 0.5) * np.asarray(sizes)
    triangles = []
    for axis in range(3):
        b, c = [k for k in range(3) if k != axis]
        for side in (0, 1):
            quad = [side << axis | i << b | j << c for i, j in ((0, 0), (1, 0), (1, 1), (0, 1))]
            triangles += [quad[:3], [quad[0], quad[2], quad[3]]]
    return vertices, _orient_outward(vertices, np.array(triangles))


def _cube(size: float) -> tuple[np.ndarray, np.ndarray]:
    return _box([size] * 3)


def _ellipsoid(radii: list[float], resolution: int) -> tuple[np.ndarray, np.ndarray]:
    segments, rings = resolution, max(2, resolution // 2)
    polar = np.pi * np.arange(1, rings) / rings
    azimuth = 2 * np.pi * np.arange(segments) / segments
    ring = np.stack(
        [np.outer(np.sin(polar), np.cos(azimuth)), np.outer(np.sin(polar), np.sin(azimuth)),
         np.outer(np.cos(polar), np.ones(segments))],
        axis=-1,
    ).reshape(-1, 3)  # fmt: skip
    vertices = np.vstack([[0.0, 0.0, 1.0], ring, [0.0, 0.0, -1.0]]) * np.asarray(radii)
    south = len(vertices) - 1
    j = np.arange(segments)
    nxt = (j + 1) % segments
    faces = [np.stack([np.zeros(segments, int), 1 + j, 1 + nxt], axis=1)]
    for r in range(rings - 2):
        top, bottom = 1 + r * segments, 1 + (r + 1) * segments
        faces.append(np.stack([top + j, bottom + j, bottom + nxt], axis=1))
        faces.append(np.stack([top + j, bottom + nxt, top + nxt], axis=1))
    last = 1 + (rings - 2) * segments
    faces.append(np.stack([np.full(segments, south), last + nxt, last + j], axis=1))
    return vertices, _orient_outward(vertices, np.vstack(faces))


def _sphere(radius: float, resolution: int) -> tuple[np.ndarray, np.ndarray]:
    return _ellipsoid([radius] * 3, resolution)


def _tetrahedron(size: float) -> tuple[np.ndarray, np.ndarray]:
    vertices = np.array([[1.0, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]]) * (size / (2 * np.sqrt(2)))
    return vertices, _orient_outward(vertices, np.array([[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]]))


# The fields of a shape's JSON form besides the parameters of a primitive.
_SHAPE_FIELDS = ("polylines", "vertices", "triangles", "primitive")

# The checks of the primitives' parameters, each called as check(value, where).
_POSITIVE = partial(check_number, sign="positive")


def _integer(minimum: int) -> Callable[[Any, Where], int]:
    return partial(check_positive_int, minimum=minimum, integral_floats=True)


def _positive_vector(length: int) -> Callable[[Any, Where], np.ndarray]:
    return partial(check_array, shape=(length,), sign="positive", expected=f"{length} positive numbers")


# name -> (dim, builder, {parameter: (default, check)}); the order is that of Shape.names().
_PRIMITIVES: dict[str, tuple[int, Callable[..., Any], dict[str, tuple[Any, Callable[[Any, str], Any]]]]] = {
    "square": (2, _square, {"size": (1.0, _POSITIVE)}),
    "circle": (2, _circle, {"radius": (0.5, _POSITIVE), "resolution": (64, _integer(3))}),
    "ellipse": (2, _ellipse, {"radii": ([0.6, 0.3], _positive_vector(2)), "resolution": (64, _integer(3))}),
    "letter_k": (2, _letter_k, {"size": (1.0, _POSITIVE)}),
    "ellipses": (
        2,
        _ellipses,
        {
            "count": (8, _integer(1)),
            "radius": (0.5, _POSITIVE),
            "radii": ([0.14, 0.07], _positive_vector(2)),
            "resolution": (32, _integer(3)),
        },
    ),
    "arrow": (2, _arrow, {"length": (1.0, _POSITIVE)}),
    "cube": (3, _cube, {"size": (1.0, _POSITIVE)}),
    "box": (3, _box, {"sizes": ([1.0, 0.6, 0.4], _positive_vector(3))}),
    "sphere": (3, _sphere, {"radius": (0.5, _POSITIVE), "resolution": (16, _integer(3))}),
    "ellipsoid": (3, _ellipsoid, {"radii": ([0.6, 0.4, 0.25], _positive_vector(3)), "resolution": (16, _integer(3))}),
    "tetrahedron": (3, _tetrahedron, {"size": (1.0, _POSITIVE)}),
}


class Shape:
    """An immutable object to move: polylines in the plane or a triangle mesh in space.

    Build one with :meth:`from_polylines`, :meth:`from_mesh`, :meth:`primitive`
    or :meth:`from_dict`; the constructor itself is private.

    Attributes
    ----------
    dim : int
        2 (polylines) or 3 (triangle mesh).
    polylines : tuple of ndarray, each of shape (N_k, 2), or None
        The polylines of a 2D shape (read-only); a closed polyline repeats its
        first point at the end. None for a 3D shape.
    vertices : ndarray, shape (V, 3), or None
        The mesh vertices of a 3D shape (read-only); None for a 2D shape.
    triangles : ndarray of int, shape (F, 3), or None
        Vertex indices of the mesh triangles (read-only), counter-clockwise
        seen from outside for the primitives; None for a 2D shape.

    Examples
    --------
    >>> from affmotion.model.shapes import Shape
    >>> k = Shape.primitive("letter_k")
    >>> k
    <Shape (primitive='letter_k', dim=2, polylines=1, points=11)>
    >>> k.bounds()
    array([[-0.42, -0.5 ],
           [ 0.42,  0.5 ]])
    >>> Shape.from_dict(k.to_dict()) == k
    True
    >>> cube = Shape.primitive("cube", size=2.0)
    >>> cube.points().shape, cube.triangles.shape
    ((8, 3), (12, 3))
    >>> cube.to_dict()
    {'primitive': 'cube', 'size': 2.0}
    """

    __slots__ = ("_dim", "_polylines", "_spec", "_triangles", "_vertices")

    def __init__(self) -> None:
        raise TypeError("Build a Shape with Shape.from_polylines, Shape.from_mesh, Shape.primitive or Shape.from_dict.")

    @classmethod
    def _fast(
        cls,
        polylines: tuple[np.ndarray, ...] | None = None,
        vertices: np.ndarray | None = None,
        triangles: np.ndarray | None = None,
        spec: tuple[str, dict[str, Any]] | None = None,
    ) -> Shape:
        """A shape from checked data, without validation."""
        self = object.__new__(cls)
        if polylines is not None:
            lines = tuple(np.array(line, dtype=float) for line in polylines)
            for line in lines:
                line.setflags(write=False)
            self._dim, self._polylines, self._vertices, self._triangles = 2, lines, None, None
        else:
            v = np.array(vertices, dtype=float)
            f = np.array(triangles, dtype=np.int64)
            v.setflags(write=False)
            f.setflags(write=False)
            self._dim, self._polylines, self._vertices, self._triangles = 3, None, v, f
        self._spec = spec
        return self

    # --- constructors -----------------------------------------------------------------

    @classmethod
    def from_polylines(cls, polylines: Iterable[ArrayLike]) -> Shape:
        """A planar shape from polylines.

        Parameters
        ----------
        polylines : iterable of array-like, each of shape (N_k, 2) with N_k >= 2
            Open or closed (first point repeated at the end) polylines.

        Returns
        -------
        Shape
            Of dim 2, holding copies of the polylines.

        Raises
        ------
        InputError
            For no polylines, a polyline of the wrong shape or with fewer
            than two points, or non-finite coordinates.

        Examples
        --------
        >>> from affmotion.model.shapes import Shape
        >>> Shape.from_polylines([[[0, 0], [1, 0], [0, 1], [0, 0]]]).points()
        array([[0., 0.],
               [1., 0.],
               [0., 1.]])
        """
        return cls._fast(polylines=_check_polylines(polylines, Where("polylines", style="quoted")))

    @classmethod
    def from_mesh(cls, vertices: ArrayLike, triangles: ArrayLike) -> Shape:
        """A spatial shape from a triangle mesh.

        Parameters
        ----------
        vertices : array-like, shape (V, 3) with V >= 3
        triangles : array-like of int, shape (F, 3) with F >= 1
            Indices into ``vertices``, three distinct ones per triangle. Give
            them counter-clockwise seen from outside for outward normals; the
            order is kept as given.

        Returns
        -------
        Shape
            Of dim 3.

        Raises
        ------
        InputError
            For wrong shapes, non-finite vertices, non-integer or
            out-of-range indices, or a triangle repeating a vertex.

        Examples
        --------
        >>> from affmotion.model.shapes import Shape
        >>> Shape.from_mesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]])
        <Shape (dim=3, vertices=3, triangles=1)>
        """
        v = _points(vertices, Where("vertices", style="quoted"), 3, 3)
        return cls._fast(vertices=v, triangles=_check_triangles(triangles, Where("triangles", style="quoted"), len(v)))

    @classmethod
    def primitive(cls, name: str, **params: Any) -> Shape:
        """A built-in shape, centred at the origin.

        Parameters
        ----------
        name : str
            One of :meth:`names`. Planar: ``"square"`` (size=1), ``"circle"``
            (radius=0.5, resolution=64), ``"ellipse"`` (radii=(0.6, 0.3),
            resolution=64), ``"letter_k"`` (size=1: a block letter K, 1 high),
            ``"ellipses"`` (count=8, radius=0.5, radii=(0.14, 0.07),
            resolution=32: small ellipses in a ring, as in the paper's FIG. 3),
            ``"arrow"`` (length=1, pointing along +x). Spatial: ``"cube"``
            (size=1), ``"box"`` (sizes=(1, 0.6, 0.4)), ``"sphere"`` (radius=0.5,
            resolution=16), ``"ellipsoid"`` (radii=(0.6, 0.4, 0.25),
            resolution=16), ``"tetrahedron"`` (size=1: the edge length).
            ``resolution`` is the number of points around a curve (the
            segments around the equator of a sphere).
        **params
            The parameters above; missing ones take their defaults.

        Returns
        -------
        Shape
            Remembering its name and parameters for :meth:`to_dict`.

        Raises
        ------
        InputError
            For an unknown name or parameter, or an invalid parameter value.

        Examples
        --------
        >>> from affmotion.model.shapes import Shape
        >>> Shape.primitive("ellipses", count=4)
        <Shape (primitive='ellipses', dim=2, polylines=4, points=128)>
        >>> Shape.primitive("sphere", resolution=8)
        <Shape (primitive='sphere', dim=3, vertices=26, triangles=48)>
        """
        return cls._primitive(name, params, Where("name", style="quoted"), lambda key: Where(key, style="quoted"))

    @classmethod
    def _primitive(
        cls,
        name: Any,
        params: Mapping[str, Any],
        name_where: Where,
        label: Callable[[str], Where],
        allow_unknown: bool = False,
    ) -> Shape:
        name = check_choice(name, name_where, tuple(_PRIMITIVES))
        dim, builder, spec = _PRIMITIVES[name]
        unknown = sorted(set(params) - set(spec), key=str)
        if unknown and not allow_unknown:
            allowed = ", ".join(repr(p) for p in spec)
            hint = did_you_mean(unknown[0], spec, quote="'")
            raise label(str(unknown[0])).problem(f"unknown parameter of {name!r}; expected one of {allowed}{hint}.")
        values = {
            key: check(params[key], label(key)) if key in params else default for key, (default, check) in spec.items()
        }
        values = {
            key: np.asarray(v, dtype=float).tolist() if isinstance(v, (list, np.ndarray)) else v
            for key, v in values.items()
        }
        geometry = builder(**values)
        if dim == 2:
            return cls._fast(polylines=geometry, spec=(name, values))
        return cls._fast(vertices=geometry[0], triangles=geometry[1], spec=(name, values))

    @staticmethod
    def names(dim: int | None = None) -> tuple[str, ...]:
        """The names of the primitives, optionally only those of one dimension.

        Parameters
        ----------
        dim : {2, 3}, optional

        Returns
        -------
        tuple of str

        Examples
        --------
        >>> from affmotion.model.shapes import Shape
        >>> Shape.names(3)
        ('cube', 'box', 'sphere', 'ellipsoid', 'tetrahedron')
        """
        dim = check_choice(dim, Where("dim", style="quoted"), (2, 3, None), expected="2, 3 or None")
        return tuple(n for n, (d, _, _) in _PRIMITIVES.items() if dim is None or d == dim)

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], *, name: str | Where = "shape", allow_unknown_fields: bool = False
    ) -> Shape:
        """A shape from its JSON form, as written by :meth:`to_dict`.

        Parameters
        ----------
        data : mapping
            ``{"polylines": [[[x, y], ...], ...]}``, or
            ``{"vertices": [[x, y, z], ...], "triangles": [[i, j, k], ...]}``,
            or ``{"primitive": NAME, PARAMETER: VALUE, ...}`` (see :meth:`primitive`).
        name : str or affmotion._validation.Where, default "shape"
            What the data is called in messages, e.g. "shape.triangles"; a
            file reader passes where in the file the shape is.
        allow_unknown_fields : bool, default False
            Ignore fields (and primitive parameters) this version does not
            know instead of refusing them.

        Returns
        -------
        Shape

        Raises
        ------
        InputError
            Naming the field and what was expected, e.g.
            "shape.triangles: expected integer indices below 8, got 9.";
            an unknown field or parameter with the known one closest to it.

        Examples
        --------
        >>> from affmotion.model.shapes import Shape
        >>> Shape.from_dict({"primitive": "circle", "radius": 2})
        <Shape (primitive='circle', dim=2, polylines=1, points=64)>
        >>> Shape.from_dict({"vertices": [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "triangles": [[0, 1, 3]]})
        Traceback (most recent call last):
        ...
        affmotion.errors.InputError: shape.triangles: expected integer indices below 3, got 3.
        """
        where = name if isinstance(name, Where) else Where(name, style="field")
        check_mapping(data, where, expected="a mapping (JSON object)")
        keys = {str(k) for k in data}
        if "primitive" in keys:
            params = {k: v for k, v in data.items() if k != "primitive"}
            return cls._primitive(
                data["primitive"], params, where.field("primitive"), where.field, allow_unknown_fields
            )
        forms = ({"polylines"}, {"vertices", "triangles"})
        form = forms[0] if "polylines" in keys else forms[1] if keys & forms[1] else None
        if form is None:
            got = ", ".join(repr(k) for k in sorted(keys)) or "no fields"
            hint = next((h for k in sorted(keys) if (h := did_you_mean(k, _SHAPE_FIELDS, quote="'"))), "")
            raise where.error("a field 'polylines', 'vertices' with 'triangles', or 'primitive'", got + hint)
        extra = sorted(k for k in keys - form if k in _SHAPE_FIELDS or not allow_unknown_fields)
        beside = " and ".join(repr(k) for k in sorted(form, reverse=True))
        if extra:
            raise where.problem(f"unexpected field {extra[0]!r} beside {beside}.")
        if form is forms[0]:
            return cls._fast(polylines=_check_polylines(data["polylines"], where.field("polylines")))
        missing = sorted(form - keys)
        if missing:
            raise where.problem(f"expected 'vertices' together with 'triangles', {missing[0]!r} is missing.")
        v = _points(data["vertices"], where.field("vertices"), 3, 3)
        return cls._fast(vertices=v, triangles=_check_triangles(data["triangles"], where.field("triangles"), len(v)))

    # --- properties -------------------------------------------------------------------

    @property
    def dim(self) -> int:
        """int: 2 for polylines, 3 for a triangle mesh."""
        return self._dim

    @property
    def polylines(self) -> tuple[np.ndarray, ...] | None:
        """tuple of ndarray, each of shape (N_k, 2), or None: the polylines of a 2D shape."""
        return self._polylines

    @property
    def vertices(self) -> np.ndarray | None:
        """ndarray, shape (V, 3), or None: the mesh vertices of a 3D shape (read-only)."""
        return self._vertices

    @property
    def triangles(self) -> np.ndarray | None:
        """ndarray of int, shape (F, 3), or None: the mesh triangles of a 3D shape (read-only)."""
        return self._triangles

    def _all_vertices(self) -> np.ndarray:
        return np.concatenate(self._polylines) if self._dim == 2 else self._vertices

    def points(self) -> np.ndarray:
        """All distinct vertices, in the order they first occur.

        Returns
        -------
        points : ndarray, shape (N, d)
            A new array; for a closed polyline its repeated end point is
            listed once. These are the points whose trajectories plots draw,
            and natural test points for an energy objective.
        """
        everything = self._all_vertices()
        _, first = np.unique(everything, axis=0, return_index=True)
        return everything[np.sort(first)]

    def bounds(self) -> np.ndarray:
        """The axis-aligned bounding box.

        Returns
        -------
        bounds : ndarray, shape (2, d)
            Row 0 the minimum, row 1 the maximum of every coordinate.
        """
        everything = self._all_vertices()
        return np.stack([everything.min(axis=0), everything.max(axis=0)])

    # --- what sweeps and exports make of a shape ---------------------------------------

    def mesh(self, width: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """A triangle mesh of the shape, for mesh, USD and glTF files.

        A 3D shape gives its own mesh. A planar one gives flat strips in
        z = 0, one quad of the given width centred on each segment of its
        polylines, so that viewers show the lines.

        Parameters
        ----------
        width : float, optional
            Strip width of a planar shape (ignored for a 3D one); default 2 %
            of the bounding box diagonal.

        Returns
        -------
        vertices : ndarray, shape (V, 3)
            New arrays; for a planar shape four corners per segment (V = 4 S).
        triangles : ndarray of int, shape (F, 3)
            Counter-clockwise seen from +z for the strips (F = 2 S).

        Raises
        ------
        InputError
            For a width that is not a positive number.

        Examples
        --------
        >>> from affmotion.model.shapes import Shape
        >>> vertices, triangles = Shape.from_polylines([[[0, 0], [1, 0]]]).mesh(width=0.2)
        >>> vertices
        array([[ 0. , -0.1,  0. ],
               [ 1. , -0.1,  0. ],
               [ 1. ,  0.1,  0. ],
               [ 0. ,  0.1,  0. ]])
        >>> triangles
        array([[0, 1, 2],
               [0, 2, 3]])
        >>> [a.shape for a in Shape.primitive("cube").mesh()]
        [(8, 3), (12, 3)]
        """
        if self._dim == 3:
            return np.array(self._vertices, dtype=float), np.array(self._triangles, dtype=np.int64)
        if width is None:
            box = self.bounds()
            width = 0.02 * float(np.linalg.norm(box[1] - box[0])) or 0.02
        half_width = 0.5 * check_number(width, Where("width", style="quoted"), sign="positive")
        starts = np.concatenate([line[:-1] for line in self._polylines])
        ends = np.concatenate([line[1:] for line in self._polylines])
        direction = ends - starts
        length = np.linalg.norm(direction, axis=1, keepdims=True)
        normal = np.divide(direction[:, ::-1] * [-1.0, 1.0], length, out=np.zeros_like(direction), where=length > 0)
        half = half_width * normal
        quads = np.stack(
            [starts - half, ends - half, ends + half, starts + half], axis=1
        )  # (S, 4, 2), counter-clockwise
        base = 4 * np.arange(len(quads))[:, None]
        triangles = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]], axis=1).reshape(-1, 3)
        flat = quads.reshape(-1, 2)
        return np.concatenate([flat, np.zeros((len(flat), 1))], axis=1), triangles

    def profile(self) -> NurbsCurve:
        """A profile curve for sweeping the shape (:func:`affmotion.model.sweep.sweep`).

        A planar shape gives its first polyline as a degree-1 B-spline curve
        (parameter: chord length; repeated points dropped); a 3D shape the
        exact ellipse (rational quadratic NURBS) through the middle of its
        bounding box, parallel to the xy-plane, with the box's half extents
        as radii — the equator of an ellipsoid, the inscribed circle of a
        cube's middle section. The exports no longer sweep this one curve:
        they sweep every one of :meth:`curves` (and move a 3D shape's mesh).

        Returns
        -------
        NurbsCurve
            Control points of shape (n, 2) for a planar shape, (9, 3) for a
            3D one.

        Raises
        ------
        InputError
            If the first polyline has fewer than two distinct points.

        Examples
        --------
        >>> from affmotion.model.shapes import Shape
        >>> line = Shape.from_polylines([[[0, 0], [3, 0], [3, 4]]]).profile()
        >>> line.degree, line.domain
        (1, (0.0, 7.0))
        >>> line([1.5, 5.0])
        array([[1.5, 0. ],
               [3. , 2. ]])
        >>> Shape.primitive("sphere", radius=2.0).profile()(0.0).round(12)
        array([2., 0., 0.])
        """
        if self._dim == 2:
            return _polyline_curve(self._polylines[0], "The shape's first polyline")
        box = self.bounds()
        center, radii = 0.5 * (box[0] + box[1]), 0.5 * (box[1] - box[0])
        unit = NurbsCurve.circle(1.0, (0.0, 0.0, 0.0))
        points = unit.control_points * np.r_[radii[:2], 0.0] + center
        return NurbsCurve.construct_fast(points, unit.weights, unit.knots, 2)

    def curves(self) -> tuple[NurbsCurve, ...]:
        """The curves of the shape, what its sweep surfaces sweep: one per polyline.

        Each polyline of a planar shape as a degree-1 B-spline curve
        (parameter: chord length; repeated points dropped), so the sweep of
        the shape is one surface per polyline — all eight ellipses of the
        ``"ellipses"`` ring, not only the first. A 3D shape is a mesh and has
        no curves: its exports move the mesh itself (a sweep needs a
        profile given explicitly).

        Returns
        -------
        tuple of NurbsCurve
            Control points (n_k, 2) each, in the order of :attr:`polylines`;
            empty for a 3D shape.

        Raises
        ------
        InputError
            If a polyline has fewer than two distinct points.

        Examples
        --------
        >>> from affmotion.model.shapes import Shape
        >>> [c.domain for c in Shape.primitive("square", size=1.0).curves()]
        [(0.0, 4.0)]
        >>> len(Shape.primitive("ellipses").curves()), Shape.primitive("cube").curves()
        (8, ())
        """
        if self._dim == 3:
            return ()
        return tuple(_polyline_curve(line, f"Polyline {k} of the shape") for k, line in enumerate(self._polylines))

    def trajectory_points(self, limit: int = 64) -> np.ndarray:
        """At most ``limit`` of the shape's :meth:`points`, evenly spread over their order.

        The points whose trajectories a ``.3dm`` export writes as exact curves.

        Parameters
        ----------
        limit : int, default 64
            The most points to return, >= 1.

        Returns
        -------
        points : ndarray, shape (min(N, limit), d)
            All N points when there are at most ``limit``; otherwise the ones
            at evenly spaced positions in :meth:`points`, first and last included.

        Raises
        ------
        InputError
            For a limit that is not an integer >= 1.

        Examples
        --------
        >>> from affmotion.model.shapes import Shape
        >>> Shape.primitive("square").trajectory_points(limit=3)
        array([[-0.5, -0.5],
               [ 0.5,  0.5],
               [-0.5,  0.5]])
        >>> Shape.primitive("cube").trajectory_points().shape
        (8, 3)
        """
        limit = check_positive_int(limit, Where("limit", style="quoted"), minimum=1)
        points = self.points()
        if len(points) > limit:
            points = points[np.linspace(0, len(points) - 1, limit).round().astype(int)]
        return points

    def to_dict(self, *, explicit: bool = False) -> dict[str, Any]:
        """The JSON form of the shape, read back by :meth:`from_dict`.

        Parameters
        ----------
        explicit : bool, default False
            Write the coordinates even for a primitive, which is otherwise
            written as its name and parameters.

        Returns
        -------
        dict
            Of plain lists, floats and ints, ready for :func:`json.dumps`.

        Examples
        --------
        >>> from affmotion.model.shapes import Shape
        >>> Shape.primitive("square", size=2).to_dict(explicit=True)
        {'polylines': [[[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0]]]}
        """
        if self._spec is not None and not explicit:
            name, values = self._spec
            return {"primitive": name, **{k: list(v) if isinstance(v, list) else v for k, v in values.items()}}
        if self._dim == 2:
            return {"polylines": [line.tolist() for line in self._polylines]}
        return {"vertices": self._vertices.tolist(), "triangles": self._triangles.tolist()}

    # --- protocol ---------------------------------------------------------------------

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Shape):
            return NotImplemented
        if self._dim != other._dim:
            return False
        if self._dim == 2:
            return len(self._polylines) == len(other._polylines) and all(
                np.array_equal(a, b) for a, b in zip(self._polylines, other._polylines)
            )
        return np.array_equal(self._vertices, other._vertices) and np.array_equal(self._triangles, other._triangles)

    __hash__ = None  # type: ignore[assignment]

    def __reduce__(self) -> tuple[Any, ...]:
        return (Shape._fast, (self._polylines, self._vertices, self._triangles, self._spec))

    def __copy__(self) -> Shape:
        return self  # immutable

    def __deepcopy__(self, memo: dict[int, Any]) -> Shape:
        return self

    def __setattr__(self, key: str, value: Any) -> None:
        if hasattr(self, "_spec"):  # set once in _fast, then frozen
            raise AttributeError(f"Shape is immutable: cannot set {key!r}.")
        object.__setattr__(self, key, value)

    def __repr__(self) -> str:
        head = f"primitive={self._spec[0]!r}, " if self._spec is not None else ""
        if self._dim == 2:
            body = f"polylines={len(self._polylines)}, points={len(self.points())}"
        else:
            body = f"vertices={len(self._vertices)}, triangles={len(self._triangles)}"
        return f"<Shape ({head}dim={self._dim}, {body})>"
