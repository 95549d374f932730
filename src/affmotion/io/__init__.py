"""Files: keyframes in, motions and sampled frames out.

Keyframe files
--------------
JSON (``.json``), documented in the README::

    {
      "format": "affmotion-keyframes", "version": 1, "dimension": 2,
      "keyframes": [
        {"matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "time": 0.0},
        {"linear": [[0, -1], [1, 0]], "translation": [3, 1], "time": 1.0}
      ],
      "test_vectors": [[1, 0], [0, 1]],          (optional, for the rigidity)
      "weights": [[1, 1], [1, 1]],               (optional)
      "test_points": [[1, 0], [0, 1]],           (optional, for the energy)
      "masses": [1, 1],                          (optional)
      "shape": {"primitive": "letter_k"}         (optional, drawn in plots)
    }

Times are given for every keyframe or for none. NumPy files hold homogeneous
matrices: ``.npy`` an array (M, d+1, d+1); ``.npz`` the arrays ``matrices``
(M, d+1, d+1) and optionally ``times`` (M,). CSV files (``.csv``, such as
``affmotion sample`` writes) have a header row and one row per keyframe:
optionally ``t`` (or ``time``) and ``frame`` (ignored), and the matrix entries
``m00, m01, …`` — all (d+1)² of them, or the first d rows. NumPy and CSV files
cannot hold test vectors, weights, test points, masses or a shape (and
``.npy`` no times): :func:`save_keyframes` refuses to drop them unless told to.
:func:`read_scene` reads the same formats from bytes (standard input),
telling them apart by their first bytes.

Motion files
------------
JSON with ``"format": "affmotion-motion"``, ``version`` (2), ``dimension``,
``degree``, ``knots``, ``coefficients`` (n × d × (d+1)), ``keyframe_times``
(the parameters of the keyframes the motion passes through) and ``info`` (how
the motion was made: objective, options, value, lower bound, stages).
Floats are written with ``repr`` precision, so a motion round-trips exactly.
Version 1 files, which kept the keyframe times in ``info``, still load; the
loaders give the times as ``info["keyframe_times"]`` either way.

Reading
-------
The readers are strict. Numbers are real numbers: strings, booleans, null and
integers beyond a float's range are refused, as are ``.npy``/``.npz`` arrays of
such types. A keyframe gives ``matrix`` or ``linear`` (with ``translation``),
never both. A field the format does not define is refused, naming the known
field closest to it; ``allow_unknown_fields=True`` ignores such fields instead
(``--allow-unknown-fields`` on the command line). Every error is a
:class:`~affmotion.errors.FileFormatError` naming the file and the field down
to the entry, e.g. ``keys.json: keyframes[2].matrix[1][0]: expected a real
number, got '1' (a string).``

Every writer goes through :func:`write_atomic_with`: a temporary file in the
same folder, then a rename, and never onto a file the user named as input.
The temporary's name carries the writing process's id
(``.out.json.affmotion-4242-k3j2h1ab.tmp.json``), so that a later write into
the folder recognises and removes those of processes that died (killed
mid-write) while it leaves those of running ones alone.
"""

from __future__ import annotations

import contextlib
import csv
import io as _io
import json
import math
import os
import re
import tempfile
import zipfile
import zlib
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._validation import (
    Where,
    check_array,
    check_choice,
    check_increasing,
    check_mapping,
    check_number,
    check_positive_int,
    did_you_mean,
)
from .._version import __version__
from ..errors import FileFormatError, InputError
from ..model.keyframes import Keyframes
from ..model.motion import AffineSplineMotion

__all__ = [
    "KEYFRAME_FORMAT",
    "MOTION_FORMAT",
    "MOTION_VERSION",
    "VERSION",
    "Scene",
    "check_not_input",
    "dropped_by",
    "frame_times",
    "keyframes_to_json",
    "load_keyframes",
    "load_motion",
    "load_motion_info",
    "load_motion_with_info",
    "load_scene",
    "motion_to_json",
    "read_motion_with_info",
    "read_scene",
    "remove_stale_temporaries",
    "samples_to_text",
    "save_keyframes",
    "save_motion",
    "write_atomic",
    "write_atomic_with",
]

KEYFRAME_FORMAT = "affmotion-keyframes"
MOTION_FORMAT = "affmotion-motion"
VERSION = 1  # of keyframe files
MOTION_VERSION = 2  # of motion files: version 2 has keyframe_times at the top level; version 1 still loads


@dataclass(frozen=True)
class Scene:
    """Keyframes with what a keyframe file may say besides them.

    Attributes
    ----------
    keyframes : Keyframes
    test_vectors : ndarray, shape (T, d), or None
    weights : ndarray, shape (T, T), or None
    test_points : ndarray, shape (P, d), or None
    masses : ndarray, shape (P,), or None
    shape : affmotion.model.shapes.Shape or None
        The object drawn in plots.
    """

    keyframes: Keyframes
    test_vectors: np.ndarray | None = None
    weights: np.ndarray | None = None
    test_points: np.ndarray | None = None
    masses: np.ndarray | None = None
    shape: Any = field(default=None)


# --- writing ----------------------------------------------------------------------------


def write_atomic_with(
    path: str | os.PathLike, write: Callable[[str], None], *, inputs: Iterable[str | os.PathLike] = ()
) -> Path:
    """Let ``write(temporary)`` make a file beside ``path``, then rename it onto ``path``.

    The temporary file ends in ``path``'s suffix, so libraries that choose a
    format by the name (matplotlib, USD, glTF) see the right one. An existing
    target keeps its permissions; a new one gets those of a plain ``open``.
    Nothing is left behind when ``write`` fails, and an old target is untouched.

    Parameters
    ----------
    path : path-like
    write : callable
        Called with the temporary file's name; must write the whole file.
    inputs : iterable of path-like
        Files the user gave as input; writing onto one of them is refused.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        When ``path`` is one of ``inputs``.
    FileNotFoundError
        When the folder does not exist.
    """
    target = Path(path)
    check_not_input(target, inputs)
    folder = target.parent
    if not folder.is_dir():
        raise FileNotFoundError(f"Cannot write {str(target)!r}: the folder {str(folder)!r} does not exist.")
    remove_stale_temporaries(folder)
    handle, temporary = tempfile.mkstemp(
        dir=folder, prefix=f".{target.name}.{_TEMPORARY_MARK}-{os.getpid()}-", suffix=f".tmp{target.suffix.lower()}"
    )
    try:
        os.close(handle)
        write(temporary)
        if target.exists():
            mode = target.stat().st_mode & 0o777
        else:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(temporary, mode)  # mkstemp made it private (0600)
        os.replace(temporary, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise
    return target


# What marks a temporary of write_atomic_with: ".{name}.affmotion-{pid}-{8 random}.tmp{suffix}".
_TEMPORARY_MARK = "affmotion"
_TEMPORARY = re.compile(rf"\..+\.{_TEMPORARY_MARK}-(?P<pid>[0-9]+)-[a-z0-9_]{{8}}\.tmp(\.[^.]*)?")


def _process_alive(pid: int) -> bool:
    """Whether a process of this id runs (on this machine); True when unsure, so nothing live is removed."""
    if pid <= 0:
        return True
    try:
        os.kill(pid, 0)  # signal 0: only asks whether the process exists
    except ProcessLookupError:
        return False
    except (PermissionError, OSError, OverflowError):
        return True  # it exists under another user, or the question cannot be asked
    return True


def remove_stale_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporaries that writers of processes no longer running left in ``folder``.

    :func:`write_atomic_with` removes its temporary on every failure it sees,
    but a process killed outright (SIGKILL, a power cut) cannot; its
    temporary's name carries its process id, by which a later write
    recognises it. Temporaries of running processes — a concurrent write —
    are left alone, and so is every file not named like a temporary.

    Parameters
    ----------
    folder : path-like

    Returns
    -------
    list of Path
        The files removed.
    """
    removed = []
    with contextlib.suppress(OSError), os.scandir(folder) as entries:
        for entry in entries:
            match = _TEMPORARY.fullmatch(entry.name)
            if match is None or _process_alive(int(match["pid"])):
                continue
            with contextlib.suppress(OSError):  # gone already, or not ours to remove
                if entry.is_file(follow_symlinks=False):
                    os.unlink(entry.path)
                    removed.append(Path(entry.path))
    return removed


def write_atomic(path: str | os.PathLike, data: str | bytes, *, inputs: Iterable[str | os.PathLike] = ()) -> Path:
    """Write text or bytes atomically, refusing to replace an input (see :func:`write_atomic_with`).

    Parameters
    ----------
    path : path-like
    data : str or bytes
    inputs : iterable of path-like
        Files the user gave as input; writing onto one of them is refused.

    Returns
    -------
    Path
    """
    payload = data.encode("utf-8") if isinstance(data, str) else data

    def write(temporary: str) -> None:
        with open(temporary, "wb") as stream:
            stream.write(payload)

    return write_atomic_with(path, write, inputs=inputs)


def check_not_input(path: str | os.PathLike, inputs: Iterable[str | os.PathLike]) -> None:
    """Raise InputError when ``path`` names the same file as one of ``inputs``."""
    target = Path(path).resolve()
    for given in inputs:
        if Path(given).resolve() == target:
            raise InputError(f"Refusing to write {path}: it is an input file; choose another output name.")


def _float_list(array: np.ndarray) -> Any:
    # json writes floats with repr, the shortest string that reads back exactly.
    return np.asarray(array, dtype=float).tolist()


def keyframes_to_json(scene: Scene | Keyframes) -> str:
    """The JSON text of a keyframe file.

    Parameters
    ----------
    scene : Scene or Keyframes

    Returns
    -------
    str
    """
    if isinstance(scene, Keyframes):
        scene = Scene(scene)
    keys = scene.keyframes
    frames = []
    for i in range(len(keys)):
        entry: dict[str, Any] = {"linear": _float_list(keys.linear[i]), "translation": _float_list(keys.translation[i])}
        if keys.times is not None:
            entry["time"] = float(keys.times[i])
        frames.append(entry)
    data: dict[str, Any] = {"format": KEYFRAME_FORMAT, "version": VERSION, "dimension": keys.dim, "keyframes": frames}
    for name in ("test_vectors", "weights", "test_points", "masses"):
        value = getattr(scene, name)
        if value is not None:
            data[name] = _float_list(value)
    if scene.shape is not None:
        data["shape"] = scene.shape.to_dict()
    return json.dumps(data, indent=1) + "\n"


def save_keyframes(
    scene: Scene | Keyframes,
    path: str | os.PathLike,
    *,
    inputs: Iterable[str | os.PathLike] = (),
    force: bool = False,
) -> Path:
    """Write keyframes (with a scene's extras) as a JSON keyframe file, or as .npy / .npz.

    Parameters
    ----------
    scene : Scene or Keyframes
    path : path-like
        ``.json``, ``.npy`` or ``.npz``.
    inputs : iterable of path-like
        Files that must not be overwritten.
    force : bool, default False
        Write a NumPy file even where it cannot hold what ``scene`` says
        (:func:`dropped_by`), dropping that.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        For another suffix, or a NumPy file that would drop the times, test
        vectors, weights, test points, masses or shape, without ``force``.
    """
    target = Path(path)
    keys = scene.keyframes if isinstance(scene, Scene) else scene
    suffix = target.suffix.lower()
    if suffix == ".json":
        return write_atomic(target, keyframes_to_json(scene), inputs=inputs)
    lost = dropped_by(scene, suffix)
    if lost and not force:
        raise InputError(
            f"Refusing to write {target}: a {suffix} file cannot hold the {', '.join(lost)}; "
            "write .json to keep them, or force the write to drop them."
        )
    buffer = _io.BytesIO()
    if suffix == ".npy":
        np.save(buffer, keys.matrices)
    elif suffix == ".npz":
        arrays = {"matrices": keys.matrices}
        if keys.times is not None:
            arrays["times"] = np.asarray(keys.times)
        np.savez(buffer, **arrays)
    else:
        raise InputError(
            f"Cannot write keyframes as {target.suffix or 'a file without suffix'}: use .json, .npy or .npz."
        )
    return write_atomic(target, buffer.getvalue(), inputs=inputs)


def dropped_by(scene: Scene | Keyframes, suffix: str) -> list[str]:
    """What of ``scene`` a keyframe file of this suffix cannot hold, in words (empty for ``.json``).

    Parameters
    ----------
    scene : Scene or Keyframes
    suffix : str
        ``".json"``, ``".npy"``, ``".npz"`` or ``".csv"``.

    Returns
    -------
    list of str
        E.g. ``["times", "test vectors"]``.
    """
    suffix = suffix.lower()
    if suffix == ".json":
        return []
    if isinstance(scene, Keyframes):
        scene = Scene(scene)
    lost = ["times"] if suffix == ".npy" and scene.keyframes.times is not None else []
    for name in ("test_vectors", "weights", "test_points", "masses", "shape"):
        if getattr(scene, name) is not None:
            lost.append(name.replace("_", " "))
    return lost


def motion_to_json(
    motion: AffineSplineMotion, info: dict[str, Any] | None = None, *, keyframe_times: ArrayLike | None = None
) -> str:
    """The JSON text of a motion file, format version 2 (see the module docstring)."""
    data = {
        "format": MOTION_FORMAT,
        "version": MOTION_VERSION,
        "dimension": motion.dim,
        "degree": motion.degree,
        "knots": _float_list(motion.knots),
        "coefficients": _float_list(motion.coefficients),
    }
    if keyframe_times is not None:
        data["keyframe_times"] = _float_list(check_array(keyframe_times, "keyframe_times", ndim=1))
    data["info"] = {"affmotion": __version__, **(info or {})}
    return json.dumps(data, indent=1, default=_json_default) + "\n"


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, (tuple, set)):
        return list(value)
    return repr(value)


def save_motion(
    motion: AffineSplineMotion,
    path: str | os.PathLike,
    *,
    info: dict[str, Any] | None = None,
    keyframe_times: ArrayLike | None = None,
    inputs: Iterable[str | os.PathLike] = (),
) -> Path:
    """Write a motion as JSON, exactly (floats with repr precision).

    Parameters
    ----------
    motion : AffineSplineMotion
    path : path-like
    info : dict, optional
        How it was made (objective, options, value, lower bound, stages, …).
    keyframe_times : array-like, shape (M,), optional
        The parameters of the keyframes the motion passes through (the file's
        top-level ``keyframe_times``).
    inputs : iterable of path-like
        Files that must not be overwritten.

    Returns
    -------
    Path
    """
    return write_atomic(path, motion_to_json(motion, info, keyframe_times=keyframe_times), inputs=inputs)


def frame_times(
    domain: tuple[float, float], fps: float | None = None, *, count: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The sampled frames of a motion on ``domain``: frame numbers and parameters.

    The one frame convention of affmotion (``affmotion sample``, the USD and
    glTF exports): with ``fps``, a frame every 1/fps from the start a, and
    the end b always the last sample — a shorter last frame, with the
    fractional number ``(b − a) · fps``, when that is not a whole number;
    with ``count``, ``count`` evenly spaced samples, both ends included.

    Parameters
    ----------
    domain : (float, float)
        The parameter interval [a, b] (seconds, for the animation formats).
    fps : float, optional
        Frames per unit of the parameter, > 0.
    count : int, optional
        Number of samples, >= 2. Give exactly one of ``fps`` and ``count``.

    Returns
    -------
    frames : ndarray, shape (F,)
        Frame numbers: 0, 1, …, and (b − a) · fps last when it is not whole
        (with ``count``: 0, 1, …, count − 1).
    times : ndarray, shape (F,)
        The parameters, increasing from a to b: ``a + frames / fps`` (with
        ``count``: ``numpy.linspace(a, b, count)``).

    Raises
    ------
    InputError
        For both or neither of ``fps`` and ``count``, a non-positive or
        non-finite ``fps``, a ``count`` below 2, or a domain that is not
        finite a <= b.

    Examples
    --------
    >>> from affmotion.io import frame_times
    >>> frames, times = frame_times((0.0, 0.1), 24)
    >>> frames.round(6).tolist(), times.round(6).tolist()
    ([0.0, 1.0, 2.0, 2.4], [0.0, 0.041667, 0.083333, 0.1])
    >>> frame_times((1.0, 2.0), count=3)[1]
    array([1. , 1.5, 2. ])
    """
    lo, hi = (float(x) for x in domain)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise InputError(f"Expected `domain` = (a, b) with finite a <= b, got ({lo}, {hi}).")
    if (fps is None) == (count is None):
        raise InputError("Give exactly one of `fps` and `count`.")
    if count is not None:
        whole_number = isinstance(count, (int, float, np.integer, np.floating)) and float(count).is_integer()
        if isinstance(count, bool) or not whole_number or count < 2:
            raise InputError(f"Expected `count` to be an integer >= 2, got {count!r}.")
        return np.arange(int(count), dtype=float), np.linspace(lo, hi, int(count))
    if isinstance(fps, bool) or not (
        isinstance(fps, (int, float, np.integer, np.floating)) and math.isfinite(fps) and fps > 0
    ):
        raise InputError(f"Expected a positive, finite `fps`, got {fps!r}.")
    span = (hi - lo) * float(fps)
    whole = math.floor(span + 1e-9)
    frames = np.arange(whole + 1, dtype=float)
    if span - whole > 1e-9:
        frames = np.append(frames, span)
    times = np.minimum(lo + frames / float(fps), hi)
    times[-1] = hi  # exactly, also where (b − a) · fps is whole up to rounding
    return frames, times


def samples_to_text(times: np.ndarray, matrices: np.ndarray, suffix: str) -> str:
    """CSV (one row per frame: frame, t, m00, m01, …) or JSON of sampled homogeneous matrices."""
    suffix = suffix.lower()
    if suffix == ".json":
        return json.dumps({"times": _float_list(times), "matrices": _float_list(matrices)}, indent=1) + "\n"
    if suffix == ".csv":
        size = matrices.shape[-1]
        out = _io.StringIO()
        writer = csv.writer(out, lineterminator="\n")
        writer.writerow(["frame", "t"] + [f"m{r}{c}" for r in range(size) for c in range(size)])
        for k, (t, m) in enumerate(zip(times, matrices)):
            writer.writerow([k, repr(float(t))] + [repr(float(x)) for x in m.ravel()])
        return out.getvalue()
    raise InputError(f"Cannot write samples as {suffix or 'a file without suffix'}: use .csv or .json.")


# --- reading ----------------------------------------------------------------------------

_KEYFRAME_FILE_FIELDS = (
    "format",
    "version",
    "dimension",
    "keyframes",
    "test_vectors",
    "weights",
    "test_points",
    "masses",
    "shape",
)
_KEYFRAME_FIELDS = ("matrix", "linear", "translation", "time")
_MOTION_FILE_FIELDS = ("format", "version", "dimension", "degree", "knots", "coefficients", "keyframe_times", "info")
_NUMPY_ARRAYS = ("matrices", "times")
_MAX_NESTING = 64  # levels of arrays and objects; the formats need fewer than ten
_MAX_DIGITS = 4000  # Python refuses to convert longer integer literals (no float holds them anyway)
_NPY_SIGNATURE = b"\x93NUMPY"
_ZIP_SIGNATURES = (b"PK\x03\x04", b"PK\x05\x06")  # an archive with members, an empty archive
_NUMPY_ERRORS = (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error)


class _JSONContentError(Exception):
    """Raised from inside json.loads for what the parser accepts but a file must not hold."""


def _parse_int(text: str) -> int:
    if len(text) > _MAX_DIGITS:
        raise _JSONContentError(f"a number of {len(text.lstrip('-'))} digits; numbers must fit a float")
    return int(text)


def _unique_fields(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    data = dict(pairs)
    if len(data) != len(pairs):
        seen: set[str] = set()
        twice = next(key for key, _ in pairs if key in seen or seen.add(key))
        raise _JSONContentError(f'the field "{twice}" appears twice in one object')
    return data


def _nesting(data: Any) -> int:
    """How deeply arrays and objects nest in ``data`` (counted without recursion; stops past the limit)."""
    deepest, stack = 0, [(data, 1)]
    while stack and deepest <= _MAX_NESTING:
        value, level = stack.pop()
        children = value.values() if isinstance(value, dict) else value if isinstance(value, list) else None
        if children is not None:
            deepest = max(deepest, level)
            stack.extend((child, level + 1) for child in children if isinstance(child, (dict, list)))
    return deepest


def _read_json(source: Path) -> tuple[dict[str, Any], Where]:
    """The top-level object of a JSON file, and where it is (for messages)."""
    where = Where.file(source)
    return _parse_json(_read_text(source, where), where), where


def _read_text(source: Path, where: Where) -> str:
    try:
        return _decoded(source.read_bytes(), where)
    except FileNotFoundError:
        raise where.problem("no such file") from None


def _decoded(data: bytes, where: Where) -> str:
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise where.problem("not a text (UTF-8) file") from None


def _parse_json(text: str, where: Where) -> dict[str, Any]:
    """The top-level object of a JSON text."""
    too_deep = f"nested too deeply (more than {_MAX_NESTING} levels of arrays and objects)"
    try:
        data = json.loads(text, parse_constant=float, parse_int=_parse_int, object_pairs_hook=_unique_fields)
    except json.JSONDecodeError as error:
        raise where.problem(f"not valid JSON: {error.msg} at line {error.lineno} column {error.colno}") from None
    except RecursionError:
        raise where.problem(too_deep) from None
    except _JSONContentError as error:
        raise where.problem(str(error)) from None
    if _nesting(data) > _MAX_NESTING:
        raise where.problem(too_deep)
    check_mapping(data, where, expected="a JSON object at the top")
    return data


def _required(data: Mapping[str, Any], where: Where, key: str, expected: str) -> Any:
    if key not in data:
        raise where.field(key).problem(f"missing; expected {expected}")
    return data[key]


def _positive_integer(data: Mapping[str, Any], where: Where, key: str) -> int:
    value = _required(data, where, key, "a positive integer")
    return check_positive_int(value, where.field(key), minimum=1, expected="a positive integer")


def _check_header(
    data: Mapping[str, Any], where: Where, kind: str, fields: tuple[str, ...], allow_unknown: bool
) -> int:
    """Check format, fields and version; return the dimension."""
    if "format" in data:
        other = {KEYFRAME_FORMAT: "a keyframe file", MOTION_FORMAT: "a motion file"}
        if data["format"] in other and data["format"] != kind:
            raise where.field("format").error(repr(kind), f"{data['format']!r} ({other[data['format']]})")
        check_choice(data["format"], where.field("format"), (kind,))
    check_mapping(data, where, fields=fields, allow_unknown=allow_unknown)
    versions = (VERSION, MOTION_VERSION) if kind == MOTION_FORMAT else (VERSION,)
    check_choice(_required(data, where, "version", str(versions[-1])), where.field("version"), versions)
    return _positive_integer(data, where, "dimension")


def load_scene(path: str | os.PathLike, *, allow_unknown_fields: bool = False) -> Scene:
    """Read a keyframe file (.json, .npy or .npz) with everything it says.

    Parameters
    ----------
    path : path-like
    allow_unknown_fields : bool, default False
        Ignore fields this version does not know (in the file, in each
        keyframe, in the shape; arrays in an .npz) instead of refusing them.

    Returns
    -------
    Scene

    Raises
    ------
    FileFormatError
        (an InputError) naming the file, the field and what was expected,
        e.g. ``keys.json: keyframes[2].matrix[1][0]: expected a real number, got '1' (a string).``
        or ``keys.json: unknown field "test_vector" (did you mean "test_vectors"?)``.
    """
    source = Path(path)
    suffix = source.suffix.lower()
    where = Where.file(source)
    if suffix in (".npy", ".npz"):
        return Scene(_load_numpy(source, where, allow_unknown_fields))
    if suffix == ".csv":
        return Scene(_keyframes_from_csv(_read_text(source, where), where, allow_unknown_fields))
    if suffix != ".json":
        raise FileFormatError(
            f"{source}: unknown keyframe file type {source.suffix!r}; expected .json, .npy, .npz or .csv"
        )
    return _scene_from_json(_parse_json(_read_text(source, where), where), where, allow_unknown_fields)


def read_scene(data: bytes, name: str = "<stdin>", *, allow_unknown_fields: bool = False) -> Scene:
    """Read a keyframe file's contents (standard input, say), its format told by its first bytes.

    ``.npy`` and ``.npz`` by their signatures, JSON by a ``{`` first, CSV
    otherwise; then as :func:`load_scene`.

    Parameters
    ----------
    data : bytes
    name : str, default "<stdin>"
        Where the bytes came from, for messages.
    allow_unknown_fields : bool, default False

    Returns
    -------
    Scene

    Raises
    ------
    FileFormatError
        As :func:`load_scene`, naming ``name``.
    """
    where = Where.file(name)
    if data.startswith(_NPY_SIGNATURE) or data[:4] in _ZIP_SIGNATURES:
        return Scene(_load_numpy(data, where, allow_unknown_fields))
    if not data.strip():
        raise where.problem("empty: expected a keyframe file (JSON, CSV, .npy or .npz)")
    text = _decoded(data, where)
    if text.lstrip("\ufeff \t\r\n").startswith("{"):
        return _scene_from_json(_parse_json(text, where), where, allow_unknown_fields)
    return Scene(_keyframes_from_csv(text, where, allow_unknown_fields))


def _scene_from_json(data: dict[str, Any], where: Where, allow_unknown: bool) -> Scene:
    d = _check_header(data, where, KEYFRAME_FORMAT, _KEYFRAME_FILE_FIELDS, allow_unknown)
    keys = _read_keyframes(data, where, d, allow_unknown)
    return Scene(keys, **_read_extras(data, where, d, allow_unknown))


_CSV_ENTRY = re.compile(r"m([0-9])([0-9])")
_CSV_NUMBER = re.compile(r"[+-]?([0-9]+\.?[0-9]*|\.[0-9]+)([eE][+-]?[0-9]+)?")
_CSV_OTHER_COLUMNS = ("frame", "t", "time")


def _keyframes_from_csv(text: str, where: Where, allow_unknown: bool) -> Keyframes:
    """Keyframes from CSV: a header, then per keyframe ``t`` or ``time`` (optional) and the matrix entries ``mRC``.

    The entries are all (d+1)² of the homogeneous matrix or its first d rows;
    ``frame`` (as ``affmotion sample`` writes it) is ignored.
    """
    reader = csv.reader(_io.StringIO(text.removeprefix("\ufeff")))
    try:
        rows = [(reader.line_num, row) for row in reader if any(cell.strip() for cell in row)]
    except csv.Error as error:
        raise where.problem(f"not valid CSV: {error} (line {reader.line_num})") from None
    if not rows:
        raise where.problem("empty: expected a header row (t, m00, m01, …) and a row per keyframe")
    header = [cell.strip() for cell in rows[0][1]]
    if len(set(header)) != len(header):
        twice = next(name for i, name in enumerate(header) if name in header[:i])
        raise where.problem(f'the column "{twice}" appears twice')
    entries = {(int(m[1]), int(m[2])): j for j, m in enumerate(map(_CSV_ENTRY.fullmatch, header)) if m}
    if not entries:
        raise where.problem(f"no matrix columns (m00, m01, …) in the header {','.join(header)!r}")
    size = max(max(key) for key in entries) + 1
    grid = [f"m{r}{c}" for r in range(size) for c in range(size)]
    check_mapping(
        dict.fromkeys(name for name in header if name not in grid),
        where,
        fields=_CSV_OTHER_COLUMNS,
        allow_unknown=allow_unknown,
        what="column",
    )
    missing = [f"m{r}{c}" for r in range(size - 1) for c in range(size) if (r, c) not in entries]
    if missing or size < 2:
        raise where.problem(
            f"the matrix columns are incomplete: missing {', '.join(missing) or 'm01'} "
            f"(expected m00 … m{size - 2}{size - 1}, the last row optional)"
        )
    last_row = [entries.get((size - 1, c)) for c in range(size)]
    if any(j is None for j in last_row) and any(j is not None for j in last_row):
        given = [f"m{size - 1}{c}" for c, j in enumerate(last_row) if j is not None]
        raise where.problem(f"give the whole last matrix row or none of it, got only {', '.join(given)}")
    if "t" in header and "time" in header:
        raise where.problem('both "t" and "time" columns; give the times once')
    time_name = "t" if "t" in header else "time" if "time" in header else None
    time_column = header.index(time_name) if time_name else None
    matrices = np.zeros((len(rows) - 1, size, size))
    matrices[:, size - 1, size - 1] = 1.0  # the last row [0, …, 0, 1] where the file leaves it out
    times = np.zeros(len(rows) - 1)
    for i, (line, row) in enumerate(rows[1:]):
        if len(row) != len(header):
            raise Where(f"line {line}", where.source, "field").error(f"{len(header)} columns", str(len(row)))
        for (r, c), j in entries.items():
            matrices[i, r, c] = _csv_number(row[j], where, line, header[j])
        if time_column is not None:
            times[i] = _csv_number(row[time_column], where, line, time_name)
    try:
        return Keyframes(matrices, times=times if time_column is not None else None)
    except ValueError as error:
        raise where.problem(str(error)) from None


def _csv_number(cell: str, where: Where, line: int, column: str) -> float:
    text = cell.strip()
    if not _CSV_NUMBER.fullmatch(text):
        raise Where(f"line {line}, column {column}", where.source, "field").error("a real number", repr(cell))
    value = float(text)
    if not math.isfinite(value):  # digits beyond a float's range
        raise Where(f"line {line}, column {column}", where.source, "field").error("a real number", repr(cell))
    return value


def _read_keyframes(data: Mapping[str, Any], where: Where, d: int, allow_unknown: bool) -> Keyframes:
    frames = data.get("keyframes")
    at = where.field("keyframes")
    if not isinstance(frames, list):
        raise at.problem("missing or not a list")
    if len(frames) < 2:
        raise at.error("at least 2 keyframes", str(len(frames)))
    poses = [_read_keyframe(frame, at[i], d, allow_unknown) for i, frame in enumerate(frames)]
    times = [t for _, _, t in poses if t is not None]
    if times and len(times) != len(frames):
        raise at.problem(f"give a time for every keyframe or for none ({len(times)} of {len(frames)} have one)")
    try:
        return Keyframes(
            linear=np.array([p[0] for p in poses]), translation=np.array([p[1] for p in poses]), times=times or None
        )
    except ValueError as error:
        raise at.problem(str(error)) from None


def _read_keyframe(
    frame: Any, where: Where, d: int, allow_unknown: bool
) -> tuple[np.ndarray, np.ndarray, float | None]:
    """Linear part (d, d), translation (d,) and time (or None) of one keyframe."""
    check_mapping(frame, where)
    forms = '"matrix" or "linear" (with "translation")'
    if "matrix" in frame and ("linear" in frame or "translation" in frame):
        other = "linear" if "linear" in frame else "translation"
        raise where.error(forms, f'"matrix" together with "{other}"')
    if "matrix" not in frame and "linear" not in frame:
        unknown = [k for k in frame if k not in _KEYFRAME_FIELDS]
        hint = did_you_mean(unknown[0], ("matrix", "linear")) if unknown else ""
        got = "the fields " + ", ".join(f'"{k}"' for k in frame) if frame else "an empty object"
        raise where.error(forms, got + hint)
    check_mapping(frame, where, fields=_KEYFRAME_FIELDS, allow_unknown=allow_unknown)
    if "matrix" in frame:
        matrix = check_array(frame["matrix"], where.field("matrix"), shape=(d + 1, d + 1))
        last = np.zeros(d + 1)
        last[d] = 1.0
        if not np.array_equal(matrix[d], last):
            raise where.field("matrix").problem(f"last row must be {last.tolist()}, got {matrix[d].tolist()}")
        linear, translation = matrix[:d, :d], matrix[:d, d]
    else:
        linear = check_array(frame["linear"], where.field("linear"), shape=(d, d))
        translation = check_array(frame.get("translation", [0.0] * d), where.field("translation"), shape=(d,))
    time = check_number(frame["time"], where.field("time")) if "time" in frame else None
    return linear, translation, time


def _read_extras(data: Mapping[str, Any], where: Where, d: int, allow_unknown: bool) -> dict[str, Any]:
    """Test vectors, weights, test points, masses and the shape a keyframe file gives."""
    extras: dict[str, Any] = {}
    if "test_vectors" in data:
        extras["test_vectors"] = check_array(data["test_vectors"], where.field("test_vectors"), shape=(None, d))
    if "weights" in data:
        count = extras["test_vectors"].shape[0] if "test_vectors" in extras else d
        extras["weights"] = check_array(
            data["weights"], where.field("weights"), shape=(count, count), sign="non-negative"
        )
    if "test_points" in data:
        extras["test_points"] = check_array(data["test_points"], where.field("test_points"), shape=(None, d))
    if "masses" in data:
        if "test_points" not in extras:
            raise where.field("masses").problem('given without "test_points"')
        count = extras["test_points"].shape[0]
        extras["masses"] = check_array(data["masses"], where.field("masses"), shape=(count,), sign="non-negative")
    if "shape" in data:
        from ..model.shapes import Shape

        shape = Shape.from_dict(data["shape"], name=where.field("shape"), allow_unknown_fields=allow_unknown)
        if shape.dim != d:
            raise where.field("shape").error(f"a {d}D shape", f"a {shape.dim}D one")
        extras["shape"] = shape
    return extras


def _load_numpy(source: Path | bytes, where: Where, allow_unknown: bool) -> Keyframes:
    arrays = _read_numpy(source, where, allow_unknown)
    at = where.field("matrices")
    matrices = check_array(arrays["matrices"], at, ndim=3, expected="shape (M, d+1, d+1)")
    if matrices.shape[1] != matrices.shape[2]:
        raise at.error("shape (M, d+1, d+1)", f"shape {matrices.shape}")
    times = check_array(arrays["times"], where.field("times"), ndim=1) if "times" in arrays else None
    try:
        return Keyframes(matrices, times=times)
    except ValueError as error:
        raise at.problem(str(error)) from None


def _read_numpy(source: Path | bytes, where: Where, allow_unknown: bool) -> dict[str, np.ndarray]:
    """The arrays of a .npy file (``matrices``) or of an .npz archive, by name; a file or its bytes."""
    if isinstance(source, bytes):
        head, source = source[: len(_NPY_SIGNATURE)], _io.BytesIO(source)
    else:
        try:
            with open(source, "rb") as stream:
                head = stream.read(len(_NPY_SIGNATURE))
        except FileNotFoundError:
            raise where.problem("no such file") from None
    if not head.startswith(_NPY_SIGNATURE) and head[:4] not in _ZIP_SIGNATURES:
        raise where.problem("not a NumPy file: it starts with neither the .npy nor the .npz (zip) signature")
    try:
        loaded = np.load(source, allow_pickle=False)
    except _NUMPY_ERRORS as error:
        raise where.problem(f"not a readable NumPy file: {error}") from None
    if isinstance(loaded, np.ndarray):
        return {"matrices": loaded}
    with loaded:
        names = list(loaded.files)
        if "matrices" not in names:
            raise where.field("matrices").problem(f"missing; the archive holds {', '.join(names) or 'nothing'}")
        check_mapping(dict.fromkeys(names), where, fields=_NUMPY_ARRAYS, allow_unknown=allow_unknown, what="array")
        return {name: _archive_member(loaded, name, where.field(name)) for name in _NUMPY_ARRAYS if name in names}


def _archive_member(archive: Any, name: str, where: Where) -> np.ndarray:
    try:
        value = archive[name]
    except _NUMPY_ERRORS as error:
        raise where.problem(f"cannot be read: {error}") from None
    if not isinstance(value, np.ndarray):
        raise where.problem("not a NumPy array (.npy) inside the archive")
    return value


def load_keyframes(path: str | os.PathLike, *, allow_unknown_fields: bool = False) -> Keyframes:
    """Read the keyframes of a keyframe file (.json, .npy or .npz); see :func:`load_scene`."""
    return load_scene(path, allow_unknown_fields=allow_unknown_fields).keyframes


def load_motion(path: str | os.PathLike, *, allow_unknown_fields: bool = False) -> AffineSplineMotion:
    """Read a motion file written by :func:`save_motion`.

    Parameters
    ----------
    path : path-like
    allow_unknown_fields : bool, default False
        Ignore top-level fields this version does not know instead of
        refusing them (``info`` holds anything anyway).

    Raises
    ------
    FileFormatError
        (an InputError) naming the file, the field and what was expected.
    """
    return _load_motion(Path(path), allow_unknown_fields)[0]


def load_motion_info(path: str | os.PathLike, *, allow_unknown_fields: bool = False) -> dict[str, Any]:
    """The ``info`` of a motion file: how the motion was made."""
    return _load_motion(Path(path), allow_unknown_fields)[1]


def load_motion_with_info(
    path: str | os.PathLike, *, allow_unknown_fields: bool = False
) -> tuple[AffineSplineMotion, dict[str, Any]]:
    """The motion and its ``info``, from one reading of the file."""
    return _load_motion(Path(path), allow_unknown_fields)


def read_motion_with_info(
    data: bytes, name: str = "<stdin>", *, allow_unknown_fields: bool = False
) -> tuple[AffineSplineMotion, dict[str, Any]]:
    """The motion and its ``info`` from a motion file's contents (standard input, say).

    Parameters
    ----------
    data : bytes
    name : str, default "<stdin>"
        Where the bytes came from, for messages.
    allow_unknown_fields : bool, default False

    Returns
    -------
    motion : AffineSplineMotion
    info : dict
    """
    where = Where.file(name)
    return _motion_from_json(_parse_json(_decoded(data, where), where), where, allow_unknown_fields)


def _load_motion(source: Path, allow_unknown: bool) -> tuple[AffineSplineMotion, dict[str, Any]]:
    data, where = _read_json(source)
    return _motion_from_json(data, where, allow_unknown)


def _motion_from_json(
    data: dict[str, Any], where: Where, allow_unknown: bool
) -> tuple[AffineSplineMotion, dict[str, Any]]:
    d = _check_header(data, where, MOTION_FORMAT, _MOTION_FILE_FIELDS, allow_unknown)
    degree = _positive_integer(data, where, "degree")
    knots = check_array(_required(data, where, "knots", "an array"), where.field("knots"), shape=(None,))
    coefficients = check_array(
        _required(data, where, "coefficients", f"an array of shape (n, {d}, {d + 1})"),
        where.field("coefficients"),
        shape=(None, d, d + 1),
    )
    try:
        motion = AffineSplineMotion(knots, coefficients, degree)
    except ValueError as error:
        raise where.field("knots/coefficients").problem(str(error)) from None
    info = dict(check_mapping(data.get("info", {}), where.field("info")))
    if "keyframe_times" in data:  # version 2; version 1 files kept them in info
        times = check_array(data["keyframe_times"], where.field("keyframe_times"), shape=(None,))
        check_increasing(times, where.field("keyframe_times"))
        info["keyframe_times"] = times.tolist()
    return motion, info
