"""The optimised motion side by side with the baselines, in one table (``docs/math.md`` §8–9).

:func:`compare` builds every method's motion through the same keyframes, with
the same parameters and end conditions, and measures each with
:func:`~affmotion.analysis.measures.report` and a timing of its evaluation. The
:class:`Comparison` it returns prints as an aligned table and exports to a
dict or Markdown.

References
----------
.. [1] D.-E. Hyun, B. Jüttler, M.-S. Kim, "Minimizing the distortion of affine spline motions", 2002
   (Sections 2–5, eq. 4–14; the docstrings call it "the paper").
.. [2] K. Shoemake, T. Duff, "Matrix animation and polar decomposition", Proceedings of
   Graphics Interface '92 (1992), 258–264.
.. [3] M. Alexa, "Linear combination of transformations", ACM Transactions on Graphics 21(3)
   (2002), 380–387. https://doi.org/10.1145/566654.566592
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from .._validation import check_keyframe_values, check_positive_int
from ..errors import AffmotionError, InputError
from ..model.keyframes import Keyframes
from ..model.motion import Motion
from ..objectives.base import Objective
from ..objectives.rigidity import Rigidity
from ..solve.pipeline import DistortionResult, minimize_distortion
from . import baselines, measures
from .reports import markdown_table

__all__ = ["ALL_METHODS", "METHODS", "RIGID_METHODS", "Comparison", "ComparisonRow", "compare"]

METHODS = ("componentwise", "polar", "matrix_log", "optimized")
"""The methods :func:`compare` runs by default, in order (then :data:`RIGID_METHODS` for rigid keyframes)."""

RIGID_METHODS = ("rotation_spline", "rigid")
"""The methods for rigid keyframes: SciPy's RotationSpline (:func:`~affmotion.analysis.baselines.rotation_spline`)
and the rigid mode (``minimize_distortion(rigid=True)``)."""

ALL_METHODS = METHODS + RIGID_METHODS
"""Every method :func:`compare` knows."""

_BASELINES = {
    "componentwise": baselines.componentwise,
    "polar": baselines.polar,
    "matrix_log": baselines.matrix_log,
    "rotation_spline": baselines.rotation_spline,
}

# (key, header) of the table's columns after "method"; the keys are those of to_dict().
COLUMNS = (
    ("R", "R"),
    ("R*", "R*"),
    ("R*_vs_optimized", "R* vs opt"),
    ("orthogonality_error", "orth err"),
    ("identity_deviation", "|AᵀA−I|"),
    ("rotation_distance", "to rotation"),
    ("det_min", "det min"),
    ("det_max", "det max"),
    ("condition_max", "cond max"),
    ("keyframe_error", "key err"),
    ("angular_acceleration_energy", "∫|ω̇|²"),
    ("point_energy", "∫|a|²"),
    ("us_per_frame", "µs/frame"),
    ("build_seconds", "build s"),
)


@dataclass(frozen=True, eq=False)
class ComparisonRow:
    """One method's line of a :class:`Comparison`.

    Attributes
    ----------
    method : str
    motion : object or None
        The motion made (None when the method failed).
    report : Mapping or None
        :func:`~affmotion.analysis.measures.report` of the motion (read-only).
    us_per_frame : float or None
        Microseconds per evaluated frame ``motion(t)``, over the comparison's
        fixed sample of parameters (best of three runs).
    build_seconds : float or None
        Wall time to make the motion (for ``"optimized"``: the whole
        :func:`~affmotion.minimize_distortion`).
    error : str or None
        Why the method could not handle the keyframes.
    result : DistortionResult or None
        For ``"optimized"`` and ``"rigid"``: everything :func:`~affmotion.minimize_distortion` returned.

    The report holds, beside :func:`~affmotion.analysis.measures.report`'s keys,
    ``angular_acceleration_energy`` (∫ |ω̇|² dt of the motion's rigid
    projection, :func:`~affmotion.analysis.measures.angular_acceleration_energy`; None
    where det A(t) <= 0 somewhere, or outside 2D and 3D) and ``point_energy``
    (Σ ∫ |x_i''|² dt of the test points, :func:`~affmotion.analysis.measures.point_energy`).
    For ``"rigid"`` the motion is the polynomial one, so ``identity_deviation``
    is its deviation from rigid before the projection, and
    ``angular_acceleration_energy`` that of ``result.rigid_motion``.
    """

    method: str
    motion: Motion | None = field(default=None, repr=False)
    report: Mapping[str, float | None] | None = None
    us_per_frame: float | None = None
    build_seconds: float | None = None
    error: str | None = None
    result: DistortionResult | None = field(default=None, repr=False)

    @property
    def ok(self) -> bool:
        """bool: whether the method made a motion."""
        return self.error is None


@dataclass(frozen=True, eq=False)
class Comparison:
    """Baselines against the optimised motion through the same keyframes; made by :func:`compare`.

    Attributes
    ----------
    keyframes : Keyframes
    times : ndarray, shape (M,)
        The keyframe parameters every method used.
    rows : tuple of ComparisonRow
        One per method, in the order asked for.
    lower_bounds : Mapping
        ``{"R": LB, "R*": LB*}``: no motion through the keyframes goes below
        (:meth:`~affmotion.Rigidity.lower_bound`).
    samples : int
        Parameters sampled per motion for the sampled measures.
    speed_samples : int
        Parameters of the timing sample.

    Examples
    --------
    >>> from affmotion import compare, examples
    >>> ex = examples.get("fig4")
    >>> table = compare(ex.keyframes, objective=ex.objective, **ex.options)
    >>> [row.method for row in table.rows]
    ['componentwise', 'polar', 'matrix_log', 'optimized']
    >>> table.ratio("optimized"), table.ratio("polar") > 1
    (1.0, True)
    >>> print(table.to_markdown().splitlines()[0])  # doctest: +ELLIPSIS
    | method | R | R* | R* vs opt | orth err | ...
    """

    keyframes: Keyframes = field(repr=False)
    times: np.ndarray = field(repr=False)
    rows: tuple[ComparisonRow, ...]
    lower_bounds: Mapping[str, float]
    samples: int
    speed_samples: int

    @property
    def methods(self) -> tuple[str, ...]:
        """tuple of str: the methods, in row order."""
        return tuple(row.method for row in self.rows)

    def __getitem__(self, method: str) -> ComparisonRow:
        for row in self.rows:
            if row.method == method:
                return row
        raise KeyError(f"No row {method!r}; the rows are {', '.join(self.methods)}.")

    def __len__(self) -> int:
        return len(self.rows)

    def ratio(self, method: str, key: str = "R*") -> float | None:
        """A method's measure divided by the optimised motion's (R* by default).

        Returns
        -------
        float or None
            None when either row failed or there is no ``"optimized"`` row,
            and when the measures say nothing about it: either beyond a
            float's range (``inf``, keyframes x 1e100) or both 0 (underflow,
            keyframes x 1e-100); ``inf`` when the optimised value is 0 and
            the other is not.
        """
        row = self[method]
        if "optimized" not in self.methods:
            return None
        best = self["optimized"]
        if not (row.ok and best.ok):
            return None
        a, b = row.report[key], best.report[key]
        if not (math.isfinite(a) and math.isfinite(b)) or a == b == 0:
            return None
        if b == 0:
            return math.inf
        return a / b

    def _values(self, row: ComparisonRow) -> dict[str, Any]:
        values: dict[str, Any] = {key: None for key, _ in COLUMNS}
        if row.ok:
            values.update(row.report)
            values["R*_vs_optimized"] = self.ratio(row.method)
            values["us_per_frame"] = row.us_per_frame
            values["build_seconds"] = row.build_seconds
        values["error"] = row.error
        return values

    def to_dict(self) -> dict[str, Any]:
        """Plain data: ``{"rows": {method: {column: value, …, "error": …}}, "lower_bounds": …, …}``.

        Values are floats or None (for failed methods, and for the keyframe
        error and ratio where they do not apply); ``"R*_vs_optimized"`` is the
        ratio R* / R*_optimized.
        """
        return {
            "rows": {row.method: self._values(row) for row in self.rows},
            "lower_bounds": dict(self.lower_bounds),
            "times": self.times.tolist(),
            "samples": self.samples,
            "speed_samples": self.speed_samples,
        }

    def _cells(self) -> tuple[list[str], list[list[str]]]:
        header = ["method"] + [title for _, title in COLUMNS] + ["note"]
        body = []
        for row in self.rows:
            values = self._values(row)
            cells = [row.method]
            for key, _ in COLUMNS:
                value = values[key]
                if key == "R*_vs_optimized":
                    cells.append(_relative(value))
                elif key in ("us_per_frame", "build_seconds"):
                    cells.append("—" if value is None else f"{value:.3g}")
                else:
                    cells.append(_number(value))
            cells.append("" if row.ok else f"failed: {row.error}")
            body.append(cells)
        return header, body

    def _footer(self) -> list[str]:
        lines = [
            ("R* vs opt: R* / R*(optimized) − 1. " if "optimized" in self.methods else "")
            + f"Lower bounds for any motion through these keyframes: R >= {self.lower_bounds['R']:.6g}, "
            f"R* >= {self.lower_bounds['R*']:.6g}."
        ]
        if "optimized" in self.methods and self["optimized"].ok:
            lines.append(_refinement_text(self["optimized"].result))
        if "optimized" in self.methods and self["optimized"].ok:
            best, bound = self["optimized"], self.lower_bounds["R*"]
            ratio = best.report["R*"] / bound if 0 < bound < math.inf else math.nan
            objective = best.result.objective if best.result is not None else None
            if not math.isfinite(ratio) and isinstance(objective, Rigidity) and objective.order == 2:
                ratio = best.result.ratio  # exact, from the problem's own units: R* and its bound beyond a float
            if math.isfinite(ratio):
                lines.append(f"Optimized R* / lower bound = {ratio:.4f}.")
        lines.append(
            f"Sampled measures over {self.samples} parameters; speed: µs per frame motion(t) "
            f"over {self.speed_samples} parameters."
        )
        return lines

    def _table(self) -> tuple[list[str], list[list[str]]]:
        """Header and rows, without the note column when no method failed."""
        header, body = self._cells()
        if not any(cells[-1] for cells in body):
            header, body = header[:-1], [cells[:-1] for cells in body]
        return header, body

    def __str__(self) -> str:
        header, body = self._table()
        table = [header] + body
        widths = [max(len(r[c]) for r in table) for c in range(len(header))]

        def line(cells: list[str]) -> str:
            parts = [cells[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(cells[1:], widths[1:])]
            if header[-1] == "note":
                parts[-1] = cells[-1].ljust(widths[-1])
            return "  ".join(parts).rstrip()

        rule = "  ".join("-" * w for w in widths)
        return "\n".join([line(header), rule] + [line(cells) for cells in body] + [""] + self._footer())

    def to_markdown(self) -> str:
        """The table in GitHub Markdown, with the notes below it."""
        header, body = self._table()
        align = ["left"] + ["right"] * len(COLUMNS) + (["left"] if header[-1] == "note" else [])
        return "\n".join([markdown_table(header, body, align), ""] + self._footer())

    def __repr__(self) -> str:
        return f"<Comparison ({', '.join(self.methods)}; {len(self.keyframes)} keyframes in R^{self.keyframes.dim})>"


def _refinement_text(result: DistortionResult | None) -> str:
    """What refinement the optimized row used, in one sentence."""
    if result is None:
        return ""
    last = result.stages[-1]
    how = f"{last.knots} interior knots, degree {last.degree}"
    if result.target_reached is None:
        return f"Optimized: fixed rounds of knots ({how})."
    state = "reached" if result.target_reached else "not reached within the knot budget"
    return f"Optimized: certificate-driven refinement to a target value / bound, {state} ({how})."


def _number(value: float | None) -> str:
    if value is None:
        return "—"
    if not math.isfinite(value):
        return str(value)
    if value != 0 and (abs(value) < 1e-3 or abs(value) >= 1e5):
        return f"{value:.2e}"
    return f"{value:.4g}"


def _relative(ratio: float | None) -> str:
    if ratio is None:
        return "—"
    if not math.isfinite(ratio):
        return "inf"
    if ratio < 100:
        return f"{100 * (ratio - 1):+.1f} %"
    return f"×{ratio:.3g}"


def _measures(motion: Motion, keyframes: Keyframes, samples: int, test_vectors, weights, energy_points) -> dict:
    """A row's measures, in the keyframes' own units: beyond a float's range (keyframes x 1e100: R* ~ 1e400)
    they are inf, as the results' values are, without a warning for each."""
    with np.errstate(over="ignore", invalid="ignore"):
        numbers = measures.report(motion, keyframes, samples=samples, test_vectors=test_vectors, weights=weights)
        numbers.update(_rigid_measures(motion, energy_points))
    return numbers


def _speed(motion: Motion, domain: tuple[float, float], count: int) -> float:
    """Microseconds per frame of motion(t) over `count` parameters (best of three)."""
    t = np.linspace(domain[0], domain[1], count)
    motion(t[:2])  # warm up caches
    best = math.inf
    for _ in range(3):
        start = time.perf_counter()
        motion(t)
        best = min(best, time.perf_counter() - start)
    return 1e6 * best / count


def _rigid_measures(motion: Motion, points: Any) -> dict[str, float | None]:
    """∫ |ω̇|² of the rigid projection (None where it has none) and the test points' ∫ |a|²."""
    try:
        omega = measures.angular_acceleration_energy(motion) if motion.dim in (2, 3) else None
    except InputError:  # det A(t) <= 0 somewhere: no rotation to project onto
        omega = None
    return {"angular_acceleration_energy": omega, "point_energy": measures.point_energy(motion, points)}


def _is_rigid(keyframes: Keyframes) -> bool:
    from ..model.rigid_projection import check_rigid_keyframes

    try:
        check_rigid_keyframes(keyframes)
    except InputError:
        return False
    return keyframes.dim in (2, 3)


def compare(
    keyframes: Keyframes,
    methods: tuple[str, ...] | list[str] | None = None,
    objective: Objective | None = None,
    *,
    samples: int = 2001,
    speed_samples: int = 20_000,
    **options: Any,
) -> Comparison:
    """Make every method's motion through the keyframes and measure them side by side.

    Parameters
    ----------
    keyframes : Keyframes
        M >= 2 keyframes in R^d.
    methods : sequence of str, optional
        Any of :data:`ALL_METHODS`, each at most once; the rows keep this order.
        Default :data:`METHODS`, and :data:`RIGID_METHODS` after them when the
        keyframes are rigid (rotations in 2D or 3D). ``"optimized"`` is
        :func:`~affmotion.minimize_distortion`, ``"rigid"`` its rigid mode
        (``rigid=True``, with ``bc`` and ``max_iter`` from ``options``); the others
        are the :mod:`~affmotion.analysis.baselines`.
    objective : Objective, optional
        For ``"optimized"``; default ``Rigidity(order=2)`` (R*). When it is a
        :class:`~affmotion.Rigidity`, its test vectors and weights are also
        those of every row's R, R* and orthogonality error.
    samples : int, default 2001
        Parameters sampled per motion for :func:`~affmotion.analysis.measures.report`.
    speed_samples : int, default 20000
        Parameters of the evaluation timing (the same for every method).
    **options
        Keyword arguments of :func:`~affmotion.minimize_distortion`. Only
        ``times`` and ``bc`` are shared with the baselines; the rest go to
        ``"optimized"`` alone, with the defaults of ``minimize_distortion``:
        refinement by the certificate to within 1 % of the bound unless
        ``knots_per_interval`` fixes the knots or ``target_ratio`` says
        otherwise. The table's footer says what was used.

    Returns
    -------
    Comparison
        A method that cannot handle the keyframes (say, ``matrix_log`` of a
        keyframe with det < 0) gets a row with the reason instead of numbers.

    Raises
    ------
    InputError
        For anything but Keyframes, keyframes no motion is computed through
        (a singular linear part, entries beyond 1e300: the policy of every
        command and function, see the README), an
        unknown or repeated method, an objective that is not an Objective, or
        bad ``times`` or ``bc`` (which every method would reject).

    See Also
    --------
    affmotion.analysis.measures.report, affmotion.analysis.baselines

    Examples
    --------
    >>> from affmotion import compare, examples
    >>> ex = examples.get("fig4")
    >>> table = compare(ex.keyframes, objective=ex.objective, **ex.options)
    >>> print(table)  # doctest: +SKIP
    method             R     R*  R* vs opt  orth err  |AᵀA−I|  to rotation  det min  det max  cond max   key err  µs/frame   build s
    -------------  -----  -----  ---------  --------  -------  -----------  -------  -------  --------  --------  --------  --------
    componentwise   15.9  127.7   +136.4 %    0.3456    1.365       0.5772    0.594    1.202         2  8.88e-16     0.077  0.000223
    polar          12.23  59.98    +11.0 %  2.78e-16    1.328       0.5712    0.594    1.406     2.058  6.11e-16     0.706   0.00216
    matrix_log     14.74  121.6   +125.1 %    0.2682    1.357       0.5768    0.594    1.268     2.001  1.89e-15      1.14     0.197
    optimized      12.47  54.02     +0.0 %   0.02272    1.295       0.5656    0.594    1.529     2.136  2.22e-16    0.0804    0.0238
    <BLANKLINE>
    R* vs opt: R* / R*(optimized) − 1. Lower bounds for any motion through these keyframes: R >= 9.8266, R* >= 50.9869.
    Optimized R* / lower bound = 1.0594.
    Sampled measures over 2001 parameters; speed: µs per frame motion(t) over 20000 parameters.
    >>> table.ratio("componentwise") > table.ratio("polar") > 1
    True
    """
    if not isinstance(keyframes, Keyframes):
        raise InputError(f"Expected `keyframes` to be Keyframes, got {type(keyframes).__name__}.")
    check_keyframe_values(keyframes.linear, keyframes.translation, "keyframes")
    if methods is None:
        methods = METHODS + RIGID_METHODS if _is_rigid(keyframes) else METHODS
    if isinstance(methods, str):
        methods = (methods,)
    methods = tuple(methods)
    for name in methods:
        if name not in ALL_METHODS:
            raise InputError(f"Unknown method {name!r} in `methods`; choose from {', '.join(ALL_METHODS)}.")
    if len(set(methods)) != len(methods):
        raise InputError(f"Expected each method at most once in `methods`, got {list(methods)}.")
    if not methods:
        raise InputError("Expected at least one method in `methods`.")
    if objective is not None and not isinstance(objective, Objective):
        raise InputError(f"Expected `objective` to be an Objective, got {type(objective).__name__}.")
    samples = check_positive_int(samples, "samples", minimum=2)
    speed_samples = check_positive_int(speed_samples, "speed_samples", minimum=2)
    bc = options.get("bc", "natural")
    if bc not in baselines.END_CONDITIONS:
        raise InputError(f"Expected `bc` to be one of {', '.join(map(repr, baselines.END_CONDITIONS))}, got {bc!r}.")
    keyframes = keyframes.resolved(options.pop("times", None))
    times = keyframes.times
    test_vectors = weights = None
    if isinstance(objective, Rigidity):
        objective.validate(keyframes.dim)
        test_vectors, weights = objective.test_vectors, objective.weights
    bound_vectors = Rigidity(test_vectors, weights, 1).resolved(keyframes.dim)
    lower_bounds = {
        "R": Rigidity(*bound_vectors, order=1).lower_bound(keyframes),
        "R*": Rigidity(*bound_vectors, order=2).lower_bound(keyframes),
    }

    rows = []
    for name in methods:
        result = None
        try:
            start = time.perf_counter()
            if name == "optimized":
                result = minimize_distortion(keyframes, objective, **options)
                motion = result.motion
            elif name == "rigid":
                result = minimize_distortion(keyframes, rigid=True, bc=bc, max_iter=options.get("max_iter", 50))
                motion = result.motion
            else:
                motion = _BASELINES[name](keyframes, bc=bc)
            build = time.perf_counter() - start
            numbers = _measures(motion, keyframes, samples, test_vectors, weights, options.get("energy_points"))
            speed = _speed(motion, motion.domain, speed_samples)
        except AffmotionError as error:  # a method that cannot handle these keyframes says why in its row
            rows.append(ComparisonRow(name, error=str(error)))
            continue
        rows.append(ComparisonRow(name, motion, MappingProxyType(numbers), speed, build, None, result))
    times = np.array(times, dtype=float)
    times.setflags(write=False)
    return Comparison(keyframes, times, tuple(rows), MappingProxyType(lower_bounds), samples, speed_samples)
