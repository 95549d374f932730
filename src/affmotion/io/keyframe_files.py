"""Keyframe files: a :class:`Scene` written as JSON, NPY or NPZ, and read from JSON, NPY, NPZ or CSV, strictly.

The formats are those of the :mod:`affmotion.io` docstring. The readers
refuse what a format does not define (naming the field closest to it) unless
told to allow unknown fields, and every error names the file and the field
down to the entry.
"""

from __future__ import annotations

import csv
import io as _io
import math
import os
import re
import zipfile
import zlib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .._validation import Where, check_array, check_keyframe_values, check_mapping, check_number, did_you_mean
from ..errors import FileFormatError, InputError
from ..model.keyframes import Keyframes
from .atomic import write_atomic
from .formats import (
    _CSV_NUMBER,
    KEYFRAME_FORMAT,
    VERSION,
    _check_header,
    _decoded,
    _float_list,
    _parse_json,
    _read_text,
    json_text,
)
from .frames import matrix_column

__all__ = ["Scene", "dropped_by", "keyframes_to_json", "load_keyframes", "load_scene", "read_scene", "save_keyframes"]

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
_NUMPY_ARRAYS = ("matrices", "times")
_NPY_SIGNATURE = b"\x93NUMPY"
_ZIP_SIGNATURES = (b"PK\x03\x04", b"PK\x05\x06")  # an archive with members, an empty archive
_NUMPY_ERRORS = (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error)
# mRC (matrices up to 10 x 10) or mR_C (any size; `sample` writes it above 10 x 10): frames.matrix_column.
_CSV_ENTRY = re.compile(r"m([0-9])([0-9])|m([0-9]+)_([0-9]+)")
_CSV_OTHER_COLUMNS = ("frame", "t", "time")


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
    return json_text(data) + "\n"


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


def load_keyframes(path: str | os.PathLike, *, allow_unknown_fields: bool = False) -> Keyframes:
    """Read the keyframes of a keyframe file (.json, .npy or .npz); see :func:`load_scene`."""
    return load_scene(path, allow_unknown_fields=allow_unknown_fields).keyframes


def _scene_from_json(data: dict[str, Any], where: Where, allow_unknown: bool) -> Scene:
    d = _check_header(data, where, KEYFRAME_FORMAT, _KEYFRAME_FILE_FIELDS, allow_unknown)
    keys = _read_keyframes(data, where, d, allow_unknown)
    return Scene(keys, **_read_extras(data, where, d, allow_unknown))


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
    entries = {_csv_entry(m): j for j, m in enumerate(map(_CSV_ENTRY.fullmatch, header)) if m}
    if len(entries) != sum(1 for name in header if _CSV_ENTRY.fullmatch(name)):
        raise where.problem("a matrix entry has two columns (say m01 and m0_1)")
    if not entries:
        raise where.problem(f"no matrix columns (m00, m01, …) in the header {','.join(header)!r}")
    size = max(max(key) for key in entries) + 1
    check_mapping(
        dict.fromkeys(name for name in header if not _CSV_ENTRY.fullmatch(name)),
        where,
        fields=_CSV_OTHER_COLUMNS,
        allow_unknown=allow_unknown,
        what="column",
    )
    missing = [matrix_column(r, c, size) for r in range(size - 1) for c in range(size) if (r, c) not in entries]
    if missing or size < 2:
        raise where.problem(
            f"the matrix columns are incomplete: missing {', '.join(missing) or 'm01'} "
            f"(expected m00 … {matrix_column(size - 2, size - 1, size)}, the last row optional)"
        )
    last_row = [entries.get((size - 1, c)) for c in range(size)]
    if any(j is None for j in last_row) and any(j is not None for j in last_row):
        given = [matrix_column(size - 1, c, size) for c, j in enumerate(last_row) if j is not None]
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
        keys = Keyframes(matrices, times=times if time_column is not None else None)
    except ValueError as error:
        raise where.problem(str(error)) from None
    return _computable(keys, where.field("keyframes"))


def _csv_entry(match: re.Match[str]) -> tuple[int, int]:
    """The (row, column) of a matrix column's name: ``m12`` or ``m1_2``."""
    return (int(match[1]), int(match[2])) if match[1] is not None else (int(match[3]), int(match[4]))


def _computable(keys: Keyframes, where: Where) -> Keyframes:
    """The keyframes, if a motion can be computed through them: the one policy of every command
    (:func:`~affmotion._validation.check_keyframe_values`: no singular linear part, no entry beyond 1e300)."""
    check_keyframe_values(keys.linear, keys.translation, where)
    return keys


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
        keys = Keyframes(
            linear=np.array([p[0] for p in poses]), translation=np.array([p[1] for p in poses]), times=times or None
        )
    except ValueError as error:
        raise at.problem(str(error)) from None
    return _computable(keys, at)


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
        keys = Keyframes(matrices, times=times)
    except ValueError as error:
        raise at.problem(str(error)) from None
    return _computable(keys, at)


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
