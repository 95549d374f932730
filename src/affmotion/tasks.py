"""The tasks of the command line as library calls: one options object per task, one function that runs it.

``affmotion optimize`` and ``affmotion fit`` work on one file; ``affmotion
batch`` (:mod:`affmotion.batch`) runs the same work on many. Both go through
this module, as black's command line and its parallel runner share one
``Mode``: the command builds the options from its arguments
(:meth:`OptimizeOptions.from_namespace`), the batch from its keyword options
(``OptimizeOptions(**options)``), and both call :func:`run_optimize` or
:func:`run_fit`, never each other.

An options object is frozen and checked once, when it is made: the type of
every field, the choices of the command line's options, the spelling of
``fit``'s ``--smoothing`` and ``--knots``. What depends on the input (``--times``
for keyframes with times of their own, ``--joint`` for a BVH file) and the
contradiction of ``--rigid`` with ``--rigidity r`` are checked by the run, so
that a batch reports them as each file's failure, as it always has. The
ranges (a degree of at least 1, a target ratio of at least 1, …) are checked
by the library function that takes them (:func:`affmotion.minimize_distortion`,
:func:`affmotion.fitting.fit`), with its own message. Messages name an option
as the command line spells it (``--refine``): the batch's keyword options are
named alike, with dashes as underscores.

Examples
--------
>>> from affmotion import examples
>>> from affmotion.io import Scene
>>> from affmotion.tasks import OptimizeOptions, run_optimize
>>> outcome = run_optimize(Scene(examples.get("fig3").keyframes), OptimizeOptions(knots_per_interval=2))
>>> outcome.converged, outcome.info["options"]["knots_per_interval"], outcome.warnings
(True, 2, ())
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ._kernel.affine import apply_rows
from ._validation import Where, check_choice, check_instance, check_number, describe
from .analysis.reports import motion_info, rigid_motion_info
from .errors import CollinearMarkersError, ComputationError, InputError
from .io import Scene, motion_to_json
from .model.keyframes import Keyframes
from .model.motion import AffineSplineMotion
from .objectives.base import Objective
from .objectives.rigidity import Rigidity
from .solve.pipeline import (
    DEFAULT_MAX_ITER,
    INSERTIONS,
    REFINEMENTS,
    DistortionResult,
    NewtonProgress,
    minimize_distortion,
)

if TYPE_CHECKING:
    from .fitting import FitResult

__all__ = [
    "FitOptions",
    "FitOutcome",
    "OptimizeOptions",
    "OptimizeOutcome",
    "Outcome",
    "convergence_warnings",
    "error_line",
    "flag_names",
    "run_fit",
    "run_optimize",
    "stage_count",
]

RIGIDITIES = ("r", "rstar")
TIMES = ("uniform", "chord", "centripetal")
END_CONDITIONS = ("natural", "not-a-knot", "clamped")
LENGTH_UNITS = ("m", "cm", "mm")  # of marker files, spelled as C3D's POINT:UNITS


# --- checks of one option ---------------------------------------------------------------


def _where(name: str) -> Where:
    """An option as messages name it: as the command line spells it (``knots_per_interval`` → ``--knots-per-interval``)."""
    return Where(f"--{name.replace('_', '-')}", style="field")


def _choice(value: Any, name: str, choices: tuple[str, ...]) -> str:
    # The phrase of argparse, which checked these options before: the same message for a typo on either side.
    if isinstance(value, str) and value in choices:
        return value
    shown = ", ".join(repr(c) for c in choices)
    raise _where(name).problem(f"invalid choice: {value!r} (choose from {shown})")


def _integer(value: Any, name: str) -> int:
    # Any integer: its range is checked by the function that takes it, with that function's message.
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise _where(name).error("an integer", describe(value))
    return int(value)


def _real(value: Any, name: str) -> float:
    return check_number(value, _where(name), finite=False, expected="a real number")


def _flag(value: Any, name: str) -> bool:
    return bool(check_choice(value, _where(name), (False, True), expected="True or False"))


def _target_ratio(value: Any) -> float | str | None:
    # "auto" (the default refinement), None or "none" (the knots alone, as the command line spells it), or R.
    if isinstance(value, str) and value in ("auto", "none"):
        return None if value == "none" else value
    return _optional(_real, value, "target_ratio")


def _optional(check: Callable[[Any, str], Any], value: Any, name: str) -> Any:
    return None if value is None else check(value, name)


def _weights(value: Any) -> tuple[float, ...] | None:
    """The energy weights: a number, numbers, or groups of numbers (``--energy 0.1,1 --energy 10``), in order."""
    if value is None:
        return None
    if isinstance(value, np.ndarray):
        value = value.tolist()
    groups = value if isinstance(value, (list, tuple)) else [value]
    words = [w for g in groups for w in (g if isinstance(g, (list, tuple)) else [g])]
    where = _where("energy")
    weights = tuple(check_number(w, where[i], finite=False, expected="a real number") for i, w in enumerate(words))
    return weights or None


def _set(options: Any, **values: Any) -> None:
    """Store the checked (converted) values in a frozen dataclass, from its ``__post_init__``."""
    for name, value in values.items():
        object.__setattr__(options, name, value)


def _from_namespace(cls: type, args: Any) -> Any:
    """The options of ``cls`` from parsed command-line arguments; a missing or None attribute is the default."""
    given = {f.name: getattr(args, f.name, None) for f in dataclasses.fields(cls)}
    return cls(**{name: value for name, value in given.items() if value is not None})


# --- optimize ---------------------------------------------------------------------------


@dataclass(frozen=True)
class OptimizeOptions:
    """How ``affmotion optimize`` makes a motion through keyframes: the options that decide the result.

    The fields are the command's options, dashes as underscores; each
    :func:`affmotion.minimize_distortion` option has its meaning there.

    Parameters
    ----------
    rigidity : {"r", "rstar"}, default "rstar"
        The measure minimised: R (first derivatives, paper eq. 12) or R* (second, eq. 13).
    energy : float or sequence of float, optional
        Weights of the test points' energy, raised in turn after the rigidity
        (eq. 14). Groups (``[[0.1], [1]]``, as repeated ``--energy``) are joined in order.
    degree : int, default 3
    times : {"uniform", "chord", "centripetal"}, optional
        Keyframe parameters for a file that gives none.
    bc : {"natural", "not-a-knot", "clamped"}, default "natural"
    refine : {"uniform", "adaptive", "maximum", "none"}, default "uniform"
    knots_per_interval : int, optional
        Given, it fixes the knots (unless ``target_ratio`` is given too).
    insert : {"all", "one"}, default "all"
    elevate : int, optional
    max_iter : int, default 200 (:data:`~affmotion.solve.pipeline.DEFAULT_MAX_ITER`)
    target_ratio : float, "auto" or "none", default "auto"
        ``"auto"``: refine to :data:`~affmotion.solve.pipeline.DEFAULT_TARGET_RATIO`
        unless ``knots_per_interval`` is given; ``"none"`` (or None): the knots alone.
    max_knots : int, optional
    rigid : bool, default False
        The rigid mode (R* with the smoothness; ``minimize_distortion(rigid=True)``).
    allow_unknown_fields : bool, default False
        Read keyframe files with fields this version does not know.

    Raises
    ------
    InputError
        For a value of the wrong type or a choice not offered.

    Examples
    --------
    >>> from affmotion.tasks import OptimizeOptions
    >>> OptimizeOptions(energy=[[0.1], [1]]).energy
    (0.1, 1.0)
    >>> OptimizeOptions(refine="sideways")
    Traceback (most recent call last):
    ...
    affmotion.errors.InputError: --refine: invalid choice: 'sideways' (choose from 'uniform', 'adaptive', 'maximum', 'none')
    """

    rigidity: str = "rstar"
    energy: tuple[float, ...] | None = None
    degree: int = 3
    times: str | None = None
    bc: str = "natural"
    refine: str = "uniform"
    knots_per_interval: int | None = None
    insert: str = "all"
    elevate: int | None = None
    max_iter: int = DEFAULT_MAX_ITER
    target_ratio: float | str | None = "auto"
    max_knots: int | None = None
    rigid: bool = False
    allow_unknown_fields: bool = False

    def __post_init__(self) -> None:
        _set(
            self,
            rigidity=_choice(self.rigidity, "rigidity", RIGIDITIES),
            energy=_weights(self.energy),
            degree=_integer(self.degree, "degree"),
            times=None if self.times is None else _choice(self.times, "times", TIMES),
            bc=_choice(self.bc, "bc", END_CONDITIONS),
            refine=_choice(self.refine, "refine", REFINEMENTS),
            knots_per_interval=_optional(_integer, self.knots_per_interval, "knots_per_interval"),
            insert=_choice(self.insert, "insert", INSERTIONS),
            elevate=_optional(_integer, self.elevate, "elevate"),
            max_iter=_integer(self.max_iter, "max_iter"),
            target_ratio=_target_ratio(self.target_ratio),
            max_knots=_optional(_integer, self.max_knots, "max_knots"),
            rigid=_flag(self.rigid, "rigid"),
            allow_unknown_fields=_flag(self.allow_unknown_fields, "allow_unknown_fields"),
        )

    @classmethod
    def from_namespace(cls, args: Any) -> OptimizeOptions:
        """The options from parsed command-line arguments (``argparse.Namespace``): the fields it has, else defaults.

        Examples
        --------
        >>> import argparse
        >>> from affmotion.tasks import OptimizeOptions
        >>> OptimizeOptions.from_namespace(argparse.Namespace(degree=5, energy=[[0.1, 1.0]], output="m.json"))
        ... # doctest: +ELLIPSIS
        OptimizeOptions(rigidity='rstar', energy=(0.1, 1.0), degree=5, ...)
        """
        return _from_namespace(cls, args)

    def to_dict(self) -> dict[str, Any]:
        """The options as JSON, in the fields' order: what ``affmotion batch`` records in ``info["batch"]``.

        ``energy`` is recorded as one group (``[[0.1, 1.0]]``), as the command
        line's ``--energy 0.1,1`` parses: ``--energy 0.1 --energy 1`` records the same.
        """
        record = dataclasses.asdict(self)
        record["energy"] = None if self.energy is None else [list(self.energy)]
        return record

    def objective(self, scene: Scene) -> Objective | None:
        """The rigidity of the scene's test vectors (None in the rigid mode, which brings its own)."""
        if self.rigid:
            return None
        return Rigidity(scene.test_vectors, scene.weights, order=1 if self.rigidity == "r" else 2)

    def solver_keywords(self, scene: Scene) -> dict[str, Any]:
        """The keyword arguments of :func:`affmotion.minimize_distortion` (and of ``compare``) for ``scene``.

        Raises
        ------
        InputError
            For ``times`` when the scene's keyframes have their own.
        """
        keywords: dict[str, Any] = dict(
            degree=self.degree,
            bc=self.bc,
            refine=self.refine,
            knots_per_interval=self.knots_per_interval,
            insert=self.insert,
            elevate=self.elevate,
            max_iter=self.max_iter,
            target_ratio=self.target_ratio,
            max_knots=self.max_knots,
        )
        if self.times is not None:
            if scene.keyframes.times is not None:
                raise InputError("--times given, but the keyframe file has its own times")
            keywords["times"] = self.times
        if self.energy:
            keywords["energy"] = list(self.energy)
            if scene.test_points is not None:
                keywords["energy_points"] = scene.test_points
                keywords["energy_masses"] = scene.masses
        return keywords


class Outcome(Protocol):
    """What a task made of one input: the motion file's text, and what a report says of it.

    :class:`OptimizeOutcome` and :class:`FitOutcome` are outcomes; ``affmotion batch`` needs no more of one.
    """

    @property
    def converged(self) -> bool: ...

    @property
    def value(self) -> float: ...

    @property
    def ratio(self) -> float | None: ...

    @property
    def warnings(self) -> tuple[str, ...]: ...

    def motion_json(self, **more_info: Any) -> str: ...


@dataclass(frozen=True)
class OptimizeOutcome:
    """The motion :func:`run_optimize` made, and its motion file's ``info``.

    Attributes
    ----------
    result : DistortionResult
    info : dict
        :func:`affmotion.analysis.reports.motion_info` of the result (with
        ``rigid_motion`` in the rigid mode): the file's ``info``.
    warnings : tuple of str
        :func:`convergence_warnings`: one sentence per stage that did not converge.
    """

    result: DistortionResult
    info: dict[str, Any]
    warnings: tuple[str, ...]

    @property
    def converged(self) -> bool:
        """Whether every Newton stage converged."""
        return self.result.converged

    @property
    def value(self) -> float:
        """The final value of the objective."""
        return self.result.value

    @property
    def ratio(self) -> float | None:
        """Value / lower bound as recorded (None for a zero bound)."""
        return self.info["ratio"]

    def motion_json(self, **more_info: Any) -> str:
        """The motion file's text: the motion, its ``info`` (with ``more_info`` after it) and the keyframe times."""
        return motion_to_json(self.result.motion, {**self.info, **more_info}, keyframe_times=self.result.times)


def run_optimize(
    scene: Scene, options: OptimizeOptions, on_iteration: Callable[[NewtonProgress], None] | None = None
) -> OptimizeOutcome:
    """The motion of one keyframe file, as ``affmotion optimize`` (and each file of ``affmotion batch``) makes it.

    Parameters
    ----------
    scene : Scene
        The keyframes with their test vectors, weights and test points.
    options : OptimizeOptions
    on_iteration : callable, optional
        Called with a :class:`~affmotion.NewtonProgress` after every Newton step (a progress display).

    Returns
    -------
    OptimizeOutcome

    Raises
    ------
    InputError
        For options the scene cannot take (``times`` for keyframes with times, the rigid mode for
        keyframes that are not rigid, …) or that contradict each other (``rigid`` with ``rigidity="r"``).
    ComputationError
        When the minimisation fails.

    Examples
    --------
    >>> from affmotion import examples
    >>> from affmotion.io import Scene
    >>> from affmotion.tasks import OptimizeOptions, run_optimize
    >>> outcome = run_optimize(Scene(examples.get("fig4").keyframes), OptimizeOptions(max_iter=1))
    >>> outcome.converged, outcome.warnings[0][:60]
    (False, 'stage 2 (insert 3 knots) did not converge: reached max_iter ')
    """
    keywords = options.solver_keywords(scene)
    # Checked here, per input, not when the options are made: a batch reports it as each file's failure, as before.
    if options.rigid and options.rigidity != "rstar":
        raise InputError("--rigid minimises R* with the smoothness; drop --rigidity")
    try:
        result = minimize_distortion(
            scene.keyframes, options.objective(scene), on_iteration=on_iteration, rigid=options.rigid, **keywords
        )
    except InputError as error:  # a range of an option: named as the command line (and the batch) spell it
        text = flag_names(str(error), _NUMERIC_OPTIONS)
        if text == str(error):
            raise
        raise InputError(text) from error
    # The test points are the scene's, recorded in the keyframe file: the motion file names only the options.
    recorded = {k: v for k, v in keywords.items() if k not in ("energy_points", "energy_masses")}
    info = motion_info(result, {**recorded, "rigid": True} if options.rigid else recorded)
    if options.rigid:
        info["rigid_motion"] = rigid_motion_info(result)
    return OptimizeOutcome(result, info, tuple(convergence_warnings(result, options.max_iter)))


def stage_count(keyframes: Keyframes, options: OptimizeOptions) -> int:
    """How many stages :func:`run_optimize` plans: what a progress display counts.

    A ``target_ratio`` adds rounds nobody can count beforehand: they are not counted.

    Examples
    --------
    >>> from affmotion import examples
    >>> from affmotion.tasks import OptimizeOptions, stage_count
    >>> stage_count(examples.get("fig3").keyframes, OptimizeOptions(knots_per_interval=2, energy=[0.1, 1]))
    5
    """
    if options.rigid:
        return 3
    if len(keyframes) == 2:
        rounds = max(options.degree - 1, 0)
    else:
        rounds = 0 if options.refine == "none" else options.knots_per_interval or 1
        if options.insert == "one":
            rounds *= len(keyframes) - 1
    return 1 + rounds + (options.elevate or 0) + len(options.energy or ())


def convergence_warnings(result: DistortionResult, budget: int) -> list[str]:
    """One sentence per stage whose Newton iteration did not converge, naming the stage.

    Parameters
    ----------
    result : DistortionResult
    budget : int
        The Newton steps a stage had (``max_iter``): a stage that used them all is told to raise it.

    Returns
    -------
    list of str
    """
    lines = []
    for number, stage in enumerate(result.stages, 1):
        if stage.converged:
            continue
        hint = " (raise --max-iter)" if stage.iterations >= budget else ""
        lines.append(
            f"stage {number} ({stage.action}) did not converge: {stage.message or 'stopped'} after "
            f"{stage.iterations} Newton steps{hint}; the motion meets the keyframes but its distortion may "
            "not be minimal"
        )
    return lines


# --- fit --------------------------------------------------------------------------------


def _smoothing_text(value: Any) -> str:
    """``--smoothing`` as the command line spells it: a number given as a number becomes its text."""
    if isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_)):
        return str(value)
    text = check_instance(value, _where("smoothing"), str, expected="gcv, a number (λ) or noise=SIGMA")
    _parse_smoothing(text)
    return text


def _parse_smoothing(text: str) -> str | float | dict[str, float]:
    if text == "gcv":
        return "gcv"
    try:
        if text.startswith("noise="):
            return {"noise": float(text[len("noise=") :])}
        return float(text)
    except ValueError:
        raise InputError(f"--smoothing {text!r}: expected gcv, a number (λ) or noise=SIGMA") from None


def _knots_text(value: Any) -> str:
    """``--knots`` as the command line spells it: ``auto`` or a number of knot spans."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_)):
        return str(value)
    text = check_instance(value, _where("knots"), str, expected="auto or a number of knot spans")
    _parse_knots(text)
    return text


def _parse_knots(text: str) -> str | int:
    if text == "auto":
        return "auto"
    try:
        return int(text)
    except ValueError:
        raise InputError(f"--knots {text!r}: expected auto or a number of knot spans") from None


def _labels(value: Any) -> tuple[str, ...] | None:
    if value is None:
        return None
    labels = [value] if isinstance(value, str) else list(value)
    where = _where("markers")
    return tuple(check_instance(label, where[i], str, expected="a marker label") for i, label in enumerate(labels))


@dataclass(frozen=True)
class FitOptions:
    """How ``affmotion fit`` fits a motion to marker trajectories or joint poses.

    ``smoothing`` and ``knots`` keep the command line's spelling (the motion
    file records it); :attr:`smoothing_value` and :attr:`knot_spans` are what
    :func:`affmotion.fitting.fit` takes.

    Parameters
    ----------
    markers : sequence of str, optional
        The markers of the body (default: every marker of the file). Not for BVH files.
    joint : str, optional
        BVH files: the joint whose global poses to fit (required for them, refused for marker files).
    smoothing : str or float, default "gcv"
        The rigidity's weight λ: ``"gcv"`` (generalised cross-validation), a number, or ``"noise=SIGMA"``.
    knots : str or int, default "auto"
        Uniform knot spans: ``"auto"`` or their number.
    degree : int, default 3
    rigid : bool, default False
        Write the rigidified fit (:func:`affmotion.fitting.rigid_spline`).
    offsets : {"auto", "none"}, default "auto"
        The markers' soft-tissue offsets (:mod:`affmotion.fitting.offsets`):
        fitted where cross-validation finds they predict the markers better, or never.
    units : {"m", "cm", "mm"}, optional
        The length unit of a marker file's coordinates. Marker CSV: default
        metres (a CSV file cannot say its unit). C3D: the file's own
        ``POINT:UNITS`` rules; ``units`` that contradict it are refused when
        the file is read, and supply the unit of a file that names none
        (default millimetres). Refused for BVH files. The data are fitted in
        metres either way (residuals in millimetres, ``noise=`` in metres).

    Raises
    ------
    InputError
        For a value of the wrong type or a ``smoothing``, ``knots`` or ``offsets`` that does not parse,
        or ``units`` that are not one of m, cm, mm.

    Examples
    --------
    >>> from affmotion.tasks import FitOptions
    >>> options = FitOptions(smoothing="noise=0.001", knots=6)
    >>> options.smoothing_value, options.knots, options.knot_spans
    ({'noise': 0.001}, '6', 6)
    >>> FitOptions(smoothing="lots")
    Traceback (most recent call last):
    ...
    affmotion.errors.InputError: --smoothing 'lots': expected gcv, a number (λ) or noise=SIGMA
    """

    markers: tuple[str, ...] | None = None
    joint: str | None = None
    smoothing: str = "gcv"
    knots: str = "auto"
    degree: int = 3
    rigid: bool = False
    offsets: str = "auto"
    units: str | None = None

    def __post_init__(self) -> None:
        _set(
            self,
            markers=_labels(self.markers),
            joint=None if self.joint is None else check_instance(self.joint, _where("joint"), str, expected="a name"),
            smoothing=_smoothing_text(self.smoothing),
            knots=_knots_text(self.knots),
            degree=_integer(self.degree, "degree"),
            rigid=_flag(self.rigid, "rigid"),
            offsets=_choice(self.offsets, "offsets", ("auto", "none")),
            units=_optional(lambda value, name: _choice(value, name, LENGTH_UNITS), self.units, "units"),
        )

    @classmethod
    def from_namespace(cls, args: Any) -> FitOptions:
        """The options from parsed command-line arguments (``argparse.Namespace``): the fields it has, else defaults."""
        return _from_namespace(cls, args)

    @property
    def smoothing_value(self) -> str | float | dict[str, float]:
        """``smoothing`` as :func:`affmotion.fitting.fit` takes it: ``"gcv"``, λ, or ``{"noise": σ}``."""
        return _parse_smoothing(self.smoothing)

    @property
    def knot_spans(self) -> str | int:
        """``knots`` as :func:`affmotion.fitting.fit` takes it: ``"auto"`` or an int."""
        return _parse_knots(self.knots)

    def to_dict(self) -> dict[str, Any]:
        """The options as JSON, in the fields' order: what ``affmotion batch`` records in ``info["batch"]``."""
        record = dataclasses.asdict(self)
        record["markers"] = None if self.markers is None else list(self.markers)
        return record


@dataclass(frozen=True)
class FitOutcome:
    """The fit :func:`run_fit` made, the motion to write and its motion file's ``info``.

    Attributes
    ----------
    result : FitResult
    motion : AffineSplineMotion
        The fitted motion, or its rigidified spline with ``rigid``.
    info : dict
        ``fit`` (the result's fields, the source, the labels, the options,
        times and residuals) and ``converged``.
    labels : tuple of str
        The markers' labels (``test point k`` for a BVH joint).
    residual_rms : ndarray, shape (K,)
        Each marker's RMS distance to ``motion`` where it is seen: the fit's
        own, or with ``rigid`` the rigidified spline's (what the file holds).
    length_unit : str or None
        ``"m"`` for markers (C3D and CSV are read in metres), None for a BVH
        joint (its file's unit).
    cautions : tuple of str
        Doubts about the options for these data (a noise level no marker system has, in metres).
    """

    result: FitResult
    motion: AffineSplineMotion
    info: dict[str, Any]
    labels: tuple[str, ...]
    residual_rms: np.ndarray
    length_unit: str | None
    cautions: tuple[str, ...] = ()

    @property
    def converged(self) -> bool:
        """Whether the fit's Newton iteration converged."""
        return self.result.converged

    @property
    def value(self) -> float:
        """The fit's final objective value."""
        return self.result.value

    @property
    def ratio(self) -> float | None:
        """Value / lower bound (None for a zero bound)."""
        return self.result.value / self.result.lower_bound if self.result.lower_bound > 0 else None

    @property
    def warnings(self) -> tuple[str, ...]:
        """The cautions about the options, and the sentence of a fit that did not converge (none when it did)."""
        unconverged = () if self.result.converged else (f"the fit did not converge: {self.result.message}",)
        return self.cautions + unconverged

    def motion_json(self, **more_info: Any) -> str:
        """The motion file's text: the motion and its ``info`` (with ``more_info`` after it)."""
        return motion_to_json(self.motion, {**self.info, **more_info})


def run_fit(path: str | os.PathLike, options: FitOptions) -> FitOutcome:
    """The fit of one data file, as ``affmotion fit`` (and each file of ``affmotion batch --task fit``) makes it.

    Parameters
    ----------
    path : path-like
        Markers (``.c3d``, ``.csv``) or a BVH file (``.bvh``, with ``options.joint``).
    options : FitOptions

    Returns
    -------
    FitOutcome

    Raises
    ------
    InputError
        For a file that cannot be read, a BVH file without ``joint``, ``joint`` or ``markers`` for the other kind.

    Examples
    --------
    >>> from affmotion.tasks import FitOptions, run_fit
    >>> run_fit("walk.bvh", FitOptions())
    Traceback (most recent call last):
    ...
    affmotion.errors.InputError: walk.bvh: a BVH file holds joints; say which with --joint NAME
    """
    from .fitting import fit, fit_markers, rigid_spline  # here: `affmotion --help` stays fast
    from .io.mocap import load_markers, read_bvh

    keywords = {"smoothing": options.smoothing_value, "knots": options.knot_spans, "degree": options.degree}
    if Path(path).suffix.lower() == ".bvh":
        if options.joint is None:
            raise InputError(f"{path}: a BVH file holds joints; say which with --joint NAME")
        if options.markers:
            raise InputError("--markers picks markers of a .c3d or .csv file; for a BVH file give --joint")
        if options.units is not None:
            raise InputError(f"--units is for marker files (.c3d, .csv); {path} is a BVH file, fitted in its own unit")
        poses = read_bvh(path, options.joint)
        result = _naming(path, fit, poses, **keywords)
        labels = [f"test point {k}" for k in range(result.body.shape[0])]
        d = result.body.shape[1]
        markers, unit = apply_rows(poses.matrices[:, :d, :], result.body), None  # what `fit` fitted
    else:
        if options.joint is not None:
            raise InputError(f"--joint is for BVH files; {path} holds markers (pick them with --markers)")
        data = load_markers(path, list(options.markers) if options.markers else None, units=options.units)
        if not options.markers:
            _check_one_body(data.markers, data.labels, path)
        result = _naming(
            path, fit_markers, data.markers, data.times, labels=data.labels, offsets=options.offsets, **keywords
        )
        labels = list(data.labels)
        markers, unit = data.markers, "m"
    motion, residuals = result.motion, result.residuals
    if options.rigid:
        motion = rigid_spline(result)
    own = not options.rigid and result.offsets is None  # the file holds the whole fit: its residuals are the fit's
    if not own:
        residuals = _residuals(motion, result.body, result.times, markers)
    info = _fit_info(result, residuals, path, labels, options, unit, own)
    rms = result.residual_rms if own else _rms(residuals)
    cautions = _cautions(options, unit) + _size_cautions(path, options, markers if unit == "m" else None)
    return FitOutcome(result, motion, info, tuple(labels), rms, unit, cautions)


# Marker systems measure to about a millimetre; a noise level above this many metres is a unit slip.
_NOISE_PLAUSIBLE = 0.05


def _cautions(options: FitOptions, unit: str | None) -> tuple[str, ...]:
    """A noise level given for markers that no marker system has (they are read in metres): likely millimetres."""
    value = options.smoothing_value
    if unit == "m" and isinstance(value, dict) and value["noise"] > _NOISE_PLAUSIBLE:
        sigma = value["noise"]
        return (
            f"--smoothing noise={sigma:g} is {sigma:g} m per coordinate, but markers are read in metres: "
            f"for {sigma:g} mm say noise={sigma / 1000:g}",
        )
    return ()


# A body more than this many metres across is unlikely to be one body's markers: more likely a file in mm or cm.
_SIZE_PLAUSIBLE = 5.0


def _size_cautions(path: str | os.PathLike, options: FitOptions, markers: np.ndarray | None) -> tuple[str, ...]:
    """A marker CSV read in metres (no ``--units``) whose body is metres across: likely millimetres or centimetres."""
    if markers is None or options.units is not None or Path(path).suffix.lower() != ".csv":
        return ()
    frames = markers[np.linspace(0, markers.shape[0] - 1, min(markers.shape[0], 500)).astype(int)]
    distance = np.linalg.norm(frames[:, :, None] - frames[:, None], axis=3)  # (F, K, K), NaN where unseen
    size = float(np.median(np.where(np.isfinite(distance), distance, 0.0).max(axis=(1, 2))))  # across, per frame
    if size <= _SIZE_PLAUSIBLE:
        return ()
    return (
        f"{path}: its markers are {size:.3g} m apart, read in metres (a CSV file cannot say its unit); "
        f"if the file is in millimetres or centimetres, say so with --units mm or --units cm",
    )


# Markers whose distance changes by more than this (std / mean over the frames) are not on one body. Measured on the
# real recordings: clusters of one segment 0.2-6 % (skin markers included), whole recordings 46-89 %.
_ONE_BODY = 0.2


def _check_one_body(markers: np.ndarray, labels: tuple[str, ...], path: str | os.PathLike) -> None:
    """Refuse all the markers of a file as one body when they plainly are not (no ``--markers`` given)."""
    frames = markers[np.linspace(0, markers.shape[0] - 1, min(markers.shape[0], 500)).astype(int)]
    distance = np.linalg.norm(frames[:, :, None] - frames[:, None], axis=3)  # (F, K, K), NaN where unseen
    seen = np.isfinite(distance)
    count = np.maximum(seen.sum(axis=0), 1)
    mean = np.where(seen, distance, 0.0).sum(axis=0) / count
    deviation = np.sqrt(np.where(seen, (distance - mean) ** 2, 0.0).sum(axis=0) / count)
    spread = np.where((mean > 0) & (seen.sum(axis=0) > 1), deviation / np.where(mean > 0, mean, 1.0), 0.0)
    i, j = np.unravel_index(int(np.argmax(spread)), spread.shape)
    if spread[i, j] > _ONE_BODY:
        raise InputError(
            f"{path}: its {len(labels)} markers do not move as one body ({labels[i]!r} and {labels[j]!r} change "
            f"their distance by {100 * spread[i, j]:.0f} %); pick one body's markers with --markers, or fit each "
            f"with --segment NAME=LABEL,…. Its markers: {', '.join(labels)}"
        )


def _naming(
    path: str | os.PathLike,
    function: Callable[..., FitResult],
    *args: Any,
    labels: tuple[str, ...] | None = None,
    **keywords: Any,
) -> FitResult:
    """``function(*args, **keywords)``, its errors about the data naming the file they came from (and the markers'
    ``labels``, for markers that cannot carry a motion)."""
    try:
        return function(*args, **keywords)
    except CollinearMarkersError as error:
        if labels is None:
            raise InputError(f"{path}: {error}") from error
        raise error.naming(labels, source=path) from error
    except InputError as error:
        if str(error).startswith(str(path)):
            raise
        raise InputError(f"{path}: {error}") from error


def _residuals(motion: AffineSplineMotion, body: np.ndarray, times: np.ndarray, markers: np.ndarray) -> np.ndarray:
    """Each marker's distance to where the motion carries it, (T, K); NaN where it is not seen."""
    return np.linalg.norm(motion.apply(body, times) - markers, axis=2)  # NaN in a gap stays NaN


def _rms(residuals: np.ndarray) -> np.ndarray:
    """The RMS over the frames where each marker is seen, as :class:`~affmotion.FitResult` has it (every marker is
    seen somewhere: the fit refuses one that is not)."""
    with np.errstate(invalid="ignore"):
        return np.sqrt(np.nanmean(residuals**2, axis=0))


def _fit_info(
    result: FitResult,
    residuals: np.ndarray,
    path: str | os.PathLike,
    labels: list[str],
    options: FitOptions,
    unit: str | None,
    whole: bool,
) -> dict[str, Any]:
    """The ``info`` of a fit's motion file (JSON: a residual of an unseen marker is null).

    ``residuals`` and ``residual_rms`` are those of the motion the file holds
    (with ``rigid`` the rigidified spline's; without the soft-tissue offsets,
    which the file does not hold; the fit's own, with them, are then kept as
    ``fit_residual_rms``; ``whole``: the file holds the whole fit, its residuals are the fit's);
    ``length_unit`` says their unit (None: the file's).
    """
    own = result.to_dict()
    if not whole:
        own["fit_residual_rms"] = own["residual_rms"]
        own["residual_rms"] = [None if not np.isfinite(x) else float(x) for x in _rms(residuals)]
    rows = [[None if not np.isfinite(x) else float(x) for x in row] for row in residuals]
    recorded = {
        "smoothing": options.smoothing,
        "knots": options.knots,
        "degree": options.degree,
        "rigid": options.rigid,
        "offsets": options.offsets,
        "units": options.units,
    }
    return {
        "fit": {
            **own,
            "source": str(path),
            "labels": labels,
            "length_unit": unit,
            "options": recorded,
            "times": result.times.tolist(),
            "residuals": rows,
        },
        "converged": result.converged,
    }


# --- errors -----------------------------------------------------------------------------

# The options of optimize whose values the library checks under the same name (`degree`, `knots_per_interval`, …).
_NUMERIC_OPTIONS = ("degree", "knots_per_interval", "elevate", "max_iter", "target_ratio", "max_knots", "energy")


def flag_names(text: str, names: tuple[str, ...]) -> str:
    """``text`` with each library parameter of ``names`` (`` `max_iter` ``) written as its option (``--max-iter``).

    Examples
    --------
    >>> from affmotion.tasks import flag_names
    >>> flag_names("Expected `knots_per_interval` to be an integer >= 0, got -1.", ("knots_per_interval",))
    'Expected --knots-per-interval to be an integer >= 0, got -1.'
    """
    for name in names:
        text = text.replace(f"`{name}`", f"--{name.replace('_', '-')}")
    return text


def error_line(error: BaseException) -> tuple[int, str]:
    """The exit code and the one line the command prints for an error (``affmotion batch`` reports the same line).

    2 and ``affmotion: error: …`` for unusable input (InputError, OSError,
    ImportError); 1 and ``affmotion: computation failed: …`` for anything else,
    naming the type of an error nobody foresaw.

    Examples
    --------
    >>> from affmotion import ComputationError, InputError
    >>> from affmotion.tasks import error_line
    >>> error_line(InputError("keys.json: empty"))
    (2, 'affmotion: error: keys.json: empty')
    >>> error_line(ZeroDivisionError("division by zero"))
    (1, 'affmotion: computation failed: ZeroDivisionError: division by zero')
    """
    if isinstance(error, (InputError, OSError, ImportError)):
        return 2, f"affmotion: error: {error}"
    if isinstance(error, ComputationError):
        return 1, f"affmotion: computation failed: {error}"
    return 1, f"affmotion: computation failed: {type(error).__name__}: {error}"
