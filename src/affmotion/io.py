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
(M, d+1, d+1) and optionally ``times`` (M,).

Motion files
------------
JSON with ``"format": "affmotion-motion"``, ``version``, ``dimension``,
``degree``, ``knots``, ``coefficients`` (n × d × (d+1)) and ``info`` (how the
motion was made: objective, options, value, lower bound, keyframe times).
Floats are written with ``repr`` precision, so a motion round-trips exactly.

Every writer goes through :func:`write_atomic_with`: a temporary file in the
same folder, then a rename, and never onto a file the user named as input.
"""

from __future__ import annotations

import contextlib
import csv
import io as _io
import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ._version import __version__
from .errors import FileFormatError, InputError
from .keyframes import Keyframes
from .motion import AffineSplineMotion

KEYFRAME_FORMAT = "affmotion-keyframes"
MOTION_FORMAT = "affmotion-motion"
VERSION = 1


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
    shape : affmotion.shapes.Shape or None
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
    handle, temporary = tempfile.mkstemp(dir=folder, prefix=f".{target.stem}.", suffix=f".tmp{target.suffix.lower()}")
    os.close(handle)
    try:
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
    scene: Scene | Keyframes, path: str | os.PathLike, *, inputs: Iterable[str | os.PathLike] = ()
) -> Path:
    """Write keyframes (with a scene's extras) as a JSON keyframe file, or as .npy / .npz.

    Parameters
    ----------
    scene : Scene or Keyframes
    path : path-like
        ``.json``, ``.npy`` or ``.npz``.
    inputs : iterable of path-like
        Files that must not be overwritten.

    Returns
    -------
    Path
    """
    target = Path(path)
    keys = scene.keyframes if isinstance(scene, Scene) else scene
    suffix = target.suffix.lower()
    if suffix == ".json":
        return write_atomic(target, keyframes_to_json(scene), inputs=inputs)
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


def motion_to_json(motion: AffineSplineMotion, info: dict[str, Any] | None = None) -> str:
    """The JSON text of a motion file (see the module docstring)."""
    data = {
        "format": MOTION_FORMAT,
        "version": VERSION,
        "dimension": motion.dim,
        "degree": motion.degree,
        "knots": _float_list(motion.knots),
        "coefficients": _float_list(motion.coefficients),
        "info": {"affmotion": __version__, **(info or {})},
    }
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
    inputs: Iterable[str | os.PathLike] = (),
) -> Path:
    """Write a motion as JSON, exactly (floats with repr precision).

    Parameters
    ----------
    motion : AffineSplineMotion
    path : path-like
    info : dict, optional
        How it was made (objective, options, value, lower bound, keyframe times, …).
    inputs : iterable of path-like
        Files that must not be overwritten.

    Returns
    -------
    Path
    """
    return write_atomic(path, motion_to_json(motion, info), inputs=inputs)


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


def _fail(path: Path, where: str, message: str) -> FileFormatError:
    return FileFormatError(f"{path}: {where}: {message}")


def _array(path: Path, where: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise _fail(path, where, f"expected numbers of shape {_shape(shape)}, got {type(value).__name__}") from None
    if array.ndim != len(shape) or any(s is not None and s != a for s, a in zip(shape, array.shape)):
        raise _fail(path, where, f"expected shape {_shape(shape)}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise _fail(path, where, "contains NaN or infinite values")
    return array


def _shape(shape: tuple[int | None, ...]) -> str:
    return "(" + ", ".join("…" if s is None else str(s) for s in shape) + (",)" if len(shape) == 1 else ")")


def _read_json(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FileFormatError(f"{path}: no such file") from None
    except UnicodeDecodeError:
        raise FileFormatError(f"{path}: not a text (UTF-8) file") from None
    try:
        data = json.loads(text, parse_constant=lambda name: float("nan"))
    except json.JSONDecodeError as error:
        raise FileFormatError(
            f"{path}: not valid JSON: {error.msg} at line {error.lineno} column {error.colno}"
        ) from None
    if not isinstance(data, dict):
        raise FileFormatError(f"{path}: expected a JSON object at the top, got {type(data).__name__}")
    return data


def _check_header(path: Path, data: dict[str, Any], kind: str) -> None:
    if data.get("format", kind) != kind:
        raise _fail(path, "format", f"expected {kind!r}, got {data.get('format')!r}")
    if "version" not in data:
        raise _fail(path, "version", f"missing; expected {VERSION}")
    if data["version"] != VERSION:
        raise _fail(path, "version", f"expected {VERSION}, got {data['version']!r}")


def _dimension(path: Path, data: dict[str, Any]) -> int:
    d = data.get("dimension")
    if isinstance(d, bool) or not isinstance(d, int) or d < 1:
        raise _fail(path, "dimension", f"expected a positive integer, got {d!r}")
    return d


def load_scene(path: str | os.PathLike) -> Scene:
    """Read a keyframe file (.json, .npy or .npz) with everything it says.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    Scene

    Raises
    ------
    FileFormatError
        (an InputError) naming the file, the field and what was expected.
    """
    source = Path(path)
    suffix = source.suffix.lower()
    if suffix in (".npy", ".npz"):
        return Scene(_load_numpy(source))
    if suffix != ".json":
        raise FileFormatError(f"{source}: unknown keyframe file type {source.suffix!r}; expected .json, .npy or .npz")
    data = _read_json(source)
    _check_header(source, data, KEYFRAME_FORMAT)
    d = _dimension(source, data)
    frames = data.get("keyframes")
    if not isinstance(frames, list):
        raise _fail(source, "keyframes", "missing or not a list")
    if len(frames) < 2:
        raise _fail(source, "keyframes", f"expected at least 2 keyframes, got {len(frames)}")
    linear, translation, times = [], [], []
    for i, frame in enumerate(frames):
        where = f"keyframes[{i}]"
        if not isinstance(frame, dict):
            raise _fail(source, where, f"expected an object, got {type(frame).__name__}")
        if "matrix" in frame:
            matrix = _array(source, f"{where}.matrix", frame["matrix"], (d + 1, d + 1))
            last = np.zeros(d + 1)
            last[d] = 1.0
            if not np.array_equal(matrix[d], last):
                raise _fail(source, f"{where}.matrix", f"last row must be {last.tolist()}, got {matrix[d].tolist()}")
            linear.append(matrix[:d, :d])
            translation.append(matrix[:d, d])
        elif "linear" in frame:
            linear.append(_array(source, f"{where}.linear", frame["linear"], (d, d)))
            translation.append(_array(source, f"{where}.translation", frame.get("translation", [0.0] * d), (d,)))
        else:
            raise _fail(source, where, 'expected "matrix" or "linear" (with "translation")')
        if "time" in frame:
            value = frame["time"]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise _fail(source, f"{where}.time", f"expected a finite number, got {value!r}")
            times.append(float(value))
    if times and len(times) != len(frames):
        raise _fail(
            source, "keyframes", f"give a time for every keyframe or for none ({len(times)} of {len(frames)} have one)"
        )
    try:
        keys = Keyframes(linear=np.array(linear), translation=np.array(translation), times=times or None)
    except ValueError as error:
        raise _fail(source, "keyframes", str(error)) from None
    extras: dict[str, Any] = {}
    if "test_vectors" in data:
        extras["test_vectors"] = _array(source, "test_vectors", data["test_vectors"], (None, d))
    if "weights" in data:
        count = extras["test_vectors"].shape[0] if "test_vectors" in extras else d
        extras["weights"] = _array(source, "weights", data["weights"], (count, count))
        if np.any(extras["weights"] < 0):
            raise _fail(source, "weights", "expected non-negative numbers")
    if "test_points" in data:
        extras["test_points"] = _array(source, "test_points", data["test_points"], (None, d))
    if "masses" in data:
        if "test_points" not in extras:
            raise _fail(source, "masses", 'given without "test_points"')
        extras["masses"] = _array(source, "masses", data["masses"], (extras["test_points"].shape[0],))
        if np.any(extras["masses"] < 0):
            raise _fail(source, "masses", "expected non-negative numbers")
    if "shape" in data:
        from .shapes import Shape

        try:
            shape = Shape.from_dict(data["shape"])
        except ValueError as error:
            raise _fail(source, "shape", str(error)) from None
        if shape.dim != d:
            raise _fail(source, "shape", f"expected a {d}D shape, got a {shape.dim}D one")
        extras["shape"] = shape
    return Scene(keys, **extras)


def _load_numpy(source: Path) -> Keyframes:
    try:
        loaded = np.load(source, allow_pickle=False)
    except FileNotFoundError:
        raise FileFormatError(f"{source}: no such file") from None
    except (ValueError, OSError) as error:
        raise FileFormatError(f"{source}: not a NumPy file: {error}") from None
    times = None
    if isinstance(loaded, np.lib.npyio.NpzFile):
        with loaded:
            if "matrices" not in loaded.files:
                raise _fail(source, "matrices", f"missing; the archive holds {', '.join(loaded.files) or 'nothing'}")
            matrices = loaded["matrices"]
            times = loaded["times"] if "times" in loaded.files else None
    else:
        matrices = loaded
    if matrices.ndim != 3 or matrices.shape[1] != matrices.shape[2]:
        raise _fail(source, "matrices", f"expected shape (M, d+1, d+1), got {matrices.shape}")
    try:
        return Keyframes(matrices, times=times)
    except ValueError as error:
        raise _fail(source, "matrices", str(error)) from None


def load_keyframes(path: str | os.PathLike) -> Keyframes:
    """Read the keyframes of a keyframe file (.json, .npy or .npz); see :func:`load_scene`."""
    return load_scene(path).keyframes


def load_motion(path: str | os.PathLike) -> AffineSplineMotion:
    """Read a motion file written by :func:`save_motion`.

    Raises
    ------
    FileFormatError
        (an InputError) naming the file, the field and what was expected.
    """
    return _load_motion(Path(path))[0]


def load_motion_info(path: str | os.PathLike) -> dict[str, Any]:
    """The ``info`` of a motion file: how the motion was made."""
    return _load_motion(Path(path))[1]


def load_motion_with_info(path: str | os.PathLike) -> tuple[AffineSplineMotion, dict[str, Any]]:
    """The motion and its ``info``, from one reading of the file."""
    return _load_motion(Path(path))


def _load_motion(source: Path) -> tuple[AffineSplineMotion, dict[str, Any]]:
    data = _read_json(source)
    _check_header(source, data, MOTION_FORMAT)
    d = _dimension(source, data)
    degree = data.get("degree")
    if isinstance(degree, bool) or not isinstance(degree, int) or degree < 1:
        raise _fail(source, "degree", f"expected a positive integer, got {degree!r}")
    knots = _array(source, "knots", data.get("knots"), (None,))
    coefficients = _array(source, "coefficients", data.get("coefficients"), (None, d, d + 1))
    try:
        motion = AffineSplineMotion(knots, coefficients, degree)
    except ValueError as error:
        raise _fail(source, "knots/coefficients", str(error)) from None
    info = data.get("info", {})
    if not isinstance(info, dict):
        raise _fail(source, "info", f"expected an object, got {type(info).__name__}")
    return motion, info
