"""Sampled frames: the one frame convention of affmotion, and the text of sampled matrices (``affmotion sample``)."""

from __future__ import annotations

import csv
import io as _io
import math
from collections.abc import Callable, Iterator

import numpy as np

from ..errors import InputError
from .formats import _float_list, json_text

__all__ = ["frame_times", "matrix_column", "sample_text", "samples_to_text"]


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


def matrix_column(row: int, column: int, size: int) -> str:
    """The CSV column of a matrix entry, as ``sample`` writes it and keyframe CSV files read it.

    ``m{row}{column}`` for matrices up to 10 × 10 (motions in up to 9
    dimensions); larger ones separate the indices, ``m{row}_{column}``, so
    that ``m0_10`` and ``m01_0`` stay apart (``m010`` would be either).

    Examples
    --------
    >>> from affmotion.io.frames import matrix_column
    >>> matrix_column(1, 2, 4), matrix_column(0, 10, 11)
    ('m12', 'm0_10')
    """
    return f"m{row}{column}" if size <= 10 else f"m{row}_{column}"


# Frames evaluated and written at a time: the first line leaves at once, and memory stays bounded.
_CHUNK_FRAMES = 2048


def sample_text(
    times: np.ndarray, matrices: np.ndarray | Callable[[np.ndarray], np.ndarray], suffix: str
) -> Iterator[str]:
    """The text of sampled homogeneous matrices in pieces, each chunk of frames evaluated as it is written.

    CSV: a header ``frame, t, m00, m01, …`` (:func:`matrix_column`) and one
    row per frame; JSON: ``{"times": [...], "matrices": [...]}``, one matrix a
    line. ``matrices`` is an array (F, n, n) or a function of a chunk of
    ``times`` giving its matrices (a motion): ``affmotion sample -o -`` then
    writes its first line before it has evaluated the last frame.

    Raises
    ------
    InputError
        For a suffix other than .csv and .json.

    Examples
    --------
    >>> import numpy as np
    >>> from affmotion.io.frames import sample_text
    >>> print("".join(sample_text(np.array([0.0]), np.eye(2)[None], ".csv")), end="")
    frame,t,m00,m01,m10,m11
    0,0.0,1.0,0.0,0.0,1.0
    """
    suffix = suffix.lower()
    if suffix not in (".csv", ".json"):
        raise InputError(f"Cannot write samples as {suffix or 'a file without suffix'}: use .csv or .json.")
    evaluate = matrices if callable(matrices) else None
    chunks = ((start, times[start : start + _CHUNK_FRAMES]) for start in range(0, max(len(times), 1), _CHUNK_FRAMES))
    first = True
    for start, part in chunks:
        block = np.asarray(evaluate(part) if evaluate is not None else matrices[start : start + len(part)])
        if suffix == ".csv":
            yield _csv_rows(start, part, block, header=first)
        else:
            yield _json_rows(times, block, first=first, last=start + _CHUNK_FRAMES >= len(times))
        first = False


def _csv_rows(start: int, times: np.ndarray, matrices: np.ndarray, *, header: bool) -> str:
    out = _io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    if header:
        size = matrices.shape[-1]
        writer.writerow(["frame", "t"] + [matrix_column(r, c, size) for r in range(size) for c in range(size)])
    for k, (t, m) in enumerate(zip(times, matrices), start=start):
        writer.writerow([k, repr(float(t))] + [repr(float(x)) for x in m.ravel()])
    return out.getvalue()


def _json_rows(times: np.ndarray, matrices: np.ndarray, *, first: bool, last: bool) -> str:
    # Strict JSON (json_text: a value beyond a double is null), one matrix a line.
    rows = ",\n".join("  " + json_text(_float_list(m), indent=None) for m in matrices)
    head = '{\n "times": ' + json_text(_float_list(times), indent=None) + ',\n "matrices": [\n' if first else ",\n"
    return head + rows + ("\n ]\n}\n" if last else "")


def samples_to_text(times: np.ndarray, matrices: np.ndarray, suffix: str) -> str:
    """CSV (one row per frame: frame, t, m00, m01, …) or JSON of sampled homogeneous matrices (:func:`sample_text`)."""
    return "".join(sample_text(times, matrices, suffix))
