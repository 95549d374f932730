"""Reading BVH files: the hierarchy, the channel values, and the world transform of each joint, frame by frame.

The convention (the file's own joint frames, as the BVH format defines them)
---------------------------------------------------------------------------
The world transform of a joint is the product, from the root down to the joint,
of each joint's local transform

    L = T(p) · R_c1 · R_c2 · R_c3,

where ``T(p)`` translates by ``p``, the joint's OFFSET with each coordinate that
has a position channel replaced by the channel's value, and ``R_c1, R_c2, R_c3`` are the elementary
rotations of the joint's rotation channels *in the order the file lists them*
(``CHANNELS 3 Zrotation Xrotation Yrotation`` gives ``R = Rz · Rx · Ry``), each a
right-handed rotation by the channel's value in degrees about that axis of the
joint's frame: intrinsic Euler angles, SciPy's ``Rotation.from_euler("ZXY", …,
degrees=True)`` with the uppercase sequence. Position channels, wherever they
stand among the channels, give the joint's position in its parent's frame
*instead of* the OFFSET, as bvhio, Blender's importer and Holden's BVH.py read
them (files with position channels on every joint, such as bvhio writes, need
this); on the usual root with OFFSET 0 replacing and adding agree. A point ``p`` given in the joint's frame is at
``W @ [p, 1]`` in the world. Lengths keep the file's units; the world is the
file's (BVH does not say which axis is up; most files are Y-up).

The frame is the file's joint frame, not a frame turned to point along the
bone: its rotation is exactly the product of the channel rotations (orthonormal
to rounding, about 1e-15), so that keyframes read from it are rigid as
:func:`~affmotion.minimize_distortion` ``(..., rigid=True)`` requires.

Why a reader of our own
-----------------------
``bvhio`` (a well-kept library, still used by the tests as an independent
check of the joint positions) gives each joint a *bone-aligned* frame, a
constant rotation away from the file's (160° for CMU's LeftHip), off
orthonormal by about 1e-6; it poses one frame at a time in Python, and it does
not stop on a file cut inside its hierarchy or announcing more frames than it
has. This reader is one pass over the tokens (no recursion, every step consumes
a token: no hang on any input), checks every field, and computes the
transforms of all frames at once with NumPy.

What is refused (:class:`~affmotion.errors.FileFormatError` naming the file and
the line): a hierarchy cut anywhere or with unbalanced braces, an unknown or
repeated channel name, a ``Frames:`` count other than the number of rows that
follow (a cut file is refused rather than read short: the count says how much
motion the file should hold, and a shorter motion read silently would be fitted
as if it were whole), a row with the wrong number of values, a value that is no
finite decimal number, a missing ``Frame Time`` or one that is not positive.

Examples
--------
>>> import tempfile, pathlib
>>> text = '''HIERARCHY
... ROOT Hips
... {
...   OFFSET 0 0 0
...   CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
...   End Site
...   {
...     OFFSET 0 1 0
...   }
... }
... MOTION
... Frames: 2
... Frame Time: 0.5
... 0 0 0 0 0 0
... 1 2 3 90 0 0
... '''
>>> path = pathlib.Path(tempfile.mkdtemp()) / "walk.bvh"
>>> _ = path.write_text(text)
>>> keys = read_bvh(path, "Hips")
>>> keys.times.tolist(), keys.matrices[1].round(12).tolist()
([0.0, 0.5], [[0.0, -1.0, 0.0, 1.0], [1.0, 0.0, 0.0, 2.0], [0.0, 0.0, 1.0, 3.0], [0.0, 0.0, 0.0, 1.0]])
"""

from __future__ import annotations

import difflib
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._validation import Where, check_positive_int, describe
from ..errors import FileFormatError, InputError
from ..model.keyframes import Keyframes
from .formats import _CSV_NUMBER

__all__ = ["BvhData", "load_bvh", "parse_bvh", "read_bvh"]

CHANNELS = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
_CANONICAL = {name.lower(): name for name in CHANNELS}
_KEYWORDS = frozenset({"{", "}", "ROOT", "JOINT", "End", "OFFSET", "CHANNELS", "MOTION", "HIERARCHY"})
_NUMBER_CHARACTERS = frozenset("0123456789+-.eE \t\r\n\f\v")


@dataclass(frozen=True)
class BvhData:
    """The content of a BVH file, checked.

    Attributes
    ----------
    joints : tuple of str
        The joint names in the file's order (roots and parents before their children; End Sites are no joints).
    parents : tuple of int
        The index of each joint's parent, -1 for a root.
    offsets : ndarray, shape (J, 3)
        Each joint's OFFSET from its parent, in the file's units.
    channels : tuple of tuple of str
        Each joint's channels, in the file's order (names as in :data:`CHANNELS`).
    frame_time : float
        Seconds per frame.
    values : ndarray, shape (T, C)
        The channel values of each frame, the joints' channels one after another (rotations in degrees).
    source : str
        The file, for messages.
    """

    joints: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    frame_time: float
    values: np.ndarray
    source: str = "<bvh>"

    @property
    def times(self) -> np.ndarray:
        """The frame times, frame index · frame time (seconds)."""
        return np.arange(self.values.shape[0]) * self.frame_time

    def index(self, joint: str) -> int:
        """The index of the joint of this name.

        Raises
        ------
        InputError
            For a name the file does not have, with the closest ones it has and the list of all.
        """
        if joint not in self.joints:
            close = difflib.get_close_matches(str(joint), self.joints, n=3)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise InputError(f"No joint named {joint!r}{hint} in {self.source}; it has {', '.join(self.joints)}.")
        return self.joints.index(joint)

    def local(self, j: int) -> tuple[np.ndarray, np.ndarray]:
        """The local rotations (T, 3, 3) and translations (T, 3) of joint ``j`` (module docstring)."""
        start = sum(len(c) for c in self.channels[:j])
        count = self.values.shape[0]
        rotation = np.broadcast_to(np.eye(3), (count, 3, 3))
        translation = np.broadcast_to(self.offsets[j], (count, 3)).copy()
        for k, name in enumerate(self.channels[j]):
            axis = "XYZ".index(name[0])
            column = self.values[:, start + k]
            if name.endswith("position"):
                translation[:, axis] = column  # the channel is the coordinate: it replaces the OFFSET's
            else:
                rotation = rotation @ _elementary(axis, np.deg2rad(column))
        return np.array(rotation), translation

    def world(self, joint: str | int) -> np.ndarray:
        """The world transforms of one joint, frame by frame: homogeneous matrices, shape (T, 4, 4)."""
        j = self.index(joint) if isinstance(joint, str) else int(joint)
        chain = []
        while j >= 0:
            chain.append(j)
            j = self.parents[j]
        rotation, translation = self.local(chain[-1])
        for k in reversed(chain[:-1]):
            r, t = self.local(k)
            translation = translation + np.einsum("fij,fj->fi", rotation, t)
            rotation = rotation @ r
        return _homogeneous(rotation, translation)

    def world_all(self) -> np.ndarray:
        """The world transforms of every joint, shape (T, J, 4, 4) (each joint's local transform computed once)."""
        count, joints = self.values.shape[0], len(self.joints)
        rotations = np.empty((count, joints, 3, 3))
        translations = np.empty((count, joints, 3))
        for j, parent in enumerate(self.parents):  # parents come before their children
            r, t = self.local(j)
            if parent < 0:
                rotations[:, j], translations[:, j] = r, t
            else:
                rotations[:, j] = rotations[:, parent] @ r
                translations[:, j] = translations[:, parent] + np.einsum("fij,fj->fi", rotations[:, parent], t)
        return _homogeneous(rotations, translations)


def _elementary(axis: int, angle: np.ndarray) -> np.ndarray:
    """Right-handed rotations by ``angle`` (radians, shape (T,)) about the coordinate axis ``axis``: (T, 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(angle.shape + (3, 3))
    i, k = (axis + 1) % 3, (axis + 2) % 3
    out[..., axis, axis] = 1.0
    out[..., i, i], out[..., i, k] = c, -s
    out[..., k, i], out[..., k, k] = s, c
    return out


def _homogeneous(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    out = np.zeros(rotation.shape[:-2] + (4, 4))
    out[..., :3, :3] = rotation
    out[..., :3, 3] = translation
    out[..., 3, 3] = 1.0
    return out


# --- parsing --------------------------------------------------------------------------------------------------


class _Tokens:
    """The hierarchy's tokens with their line numbers; every read consumes one, so that parsing ends."""

    def __init__(self, lines: list[str], where: Where) -> None:
        self.items = [(word, n + 1) for n, line in enumerate(lines) for word in line.split()]
        self.position = 0
        self.where = where

    def line(self) -> int:
        """The line of the next token (of the last one at the end)."""
        if not self.items:
            return 1
        return self.items[min(self.position, len(self.items) - 1)][1]

    def next(self, expected: str, context: str) -> str:
        """The next token; at the end, the error that the file ends where ``expected`` should come."""
        if self.position >= len(self.items):
            raise self.where.problem(f"the file ends inside the hierarchy ({context}): expected {expected}")
        word = self.items[self.position][0]
        self.position += 1
        return word

    def expect(self, keyword: str, context: str) -> None:
        word = self.next(repr(keyword), context)
        if word != keyword:
            raise self.at().error(f"{keyword!r} ({context})", repr(word))

    def at(self) -> Where:
        """The line of the token just read."""
        return self.where.field(f"line {self.items[max(self.position - 1, 0)][1]}")

    def number(self, context: str) -> float:
        word = self.next("a number", context)
        if not _CSV_NUMBER.fullmatch(word) or not np.isfinite(value := float(word)):
            raise self.at().error(f"a number ({context})", describe(word))
        return value


def _read_channels(tokens: _Tokens, name: str) -> tuple[str, ...]:
    context = f"the CHANNELS of {name}"
    word = tokens.next("the number of channels", context)
    if not (word.isdigit() and int(word) <= len(CHANNELS)):
        raise tokens.at().error(f"a number of channels from 0 to {len(CHANNELS)} ({context})", describe(word))
    found: list[str] = []
    for _ in range(int(word)):
        channel = tokens.next("a channel name", context)
        canonical = _CANONICAL.get(channel.lower())
        if canonical is None:
            close = difflib.get_close_matches(channel, CHANNELS, n=1)
            hint = f" (did you mean {close[0]}?)" if close else f" (known: {', '.join(CHANNELS)})"
            raise tokens.at().problem(f"unknown channel {channel!r} of {name}{hint}")
        if canonical in found:
            raise tokens.at().problem(f"channel {canonical} given twice for {name}")
        found.append(canonical)
    return tuple(found)


def _read_name(tokens: _Tokens, kind: str) -> str:
    """A joint's name: the words up to its opening brace (some exporters put spaces in names)."""
    words: list[str] = []
    while True:
        word = tokens.next("'{'", f"the {kind} after {' '.join(words) or kind}")
        if word == "{":
            break
        if word in _KEYWORDS:
            raise tokens.at().error(f"the {kind}'s name and '{{'", repr(word))
        words.append(word)
    if not words:
        raise tokens.at().error(f"a name after {kind}", "'{'")
    return " ".join(words)


def _read_end_site(tokens: _Tokens, parent: str) -> None:
    context = f"the End Site of {parent}"
    tokens.expect("Site", context)
    tokens.expect("{", context)
    tokens.expect("OFFSET", context)
    for _ in range(3):
        tokens.number(context)
    tokens.expect("}", context)


def _parse_hierarchy(tokens: _Tokens) -> tuple[list[str], list[int], list[list[float]], list[tuple[str, ...]]]:
    """Joints, parents, offsets and channels, reading the tokens once (a stack, no recursion)."""
    tokens.expect("HIERARCHY", "the first word of a BVH file")
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    stack: list[int] = []
    while tokens.position < len(tokens.items) or stack:
        inside = names[stack[-1]] if stack else None
        word = tokens.next("'}'", f"joint {inside} is not closed")
        if word in ("ROOT", "JOINT") and (word == "ROOT") == (inside is None):
            name = _read_name(tokens, word)
            if name in names:
                raise tokens.at().problem(f"a second joint named {name!r}")
            context = f"joint {name}"
            tokens.expect("OFFSET", context)
            offsets.append([tokens.number(f"the OFFSET of {name}") for _ in range(3)])
            tokens.expect("CHANNELS", context)
            channels.append(_read_channels(tokens, name))
            names.append(name)
            parents.append(stack[-1] if stack else -1)
            stack.append(len(names) - 1)
        elif word == "End" and inside is not None:
            _read_end_site(tokens, inside)
        elif word == "}" and inside is not None:
            stack.pop()
        else:
            expected = "ROOT" if inside is None else f"JOINT, End Site or '}}' inside joint {inside}"
            raise tokens.at().error(expected, repr(word))
    if not names:
        raise tokens.where.problem("the hierarchy has no ROOT joint")
    return names, parents, offsets, channels


def _header_value(lines: list[str], n: int, label: str, where: Where) -> tuple[str, int]:
    """The value after ``label`` on the first non-blank line from ``n`` on, and the line after it."""
    while n < len(lines) and not lines[n].strip():
        n += 1
    if n >= len(lines):
        raise where.problem(f"the MOTION section ends before its {label!r} line")
    line = lines[n].strip()
    if not line.startswith(label) or len(line[len(label) :].split()) != 1:
        raise where.field(f"line {n + 1}").error(f"{label} followed by one value", describe(line))
    return line[len(label) :].strip(), n + 1


def _parse_frames(lines: list[str], start: int, width: int, where: Where) -> tuple[float, np.ndarray]:
    """The frame time and the (T, width) channel values of the MOTION section, whose first line follows ``start``."""
    word, n = _header_value(lines, start, "Frames:", where)
    if not word.isdigit():
        raise where.field(f"line {n}").error("Frames: followed by the number of frames", describe(word))
    declared = int(word)
    word, n = _header_value(lines, n, "Frame Time:", where)
    if not (_CSV_NUMBER.fullmatch(word) and np.isfinite(float(word)) and float(word) > 0):
        raise where.field(f"line {n}").error("a positive Frame Time (seconds)", describe(word))
    frame_time = float(word)
    numbers = [k for k in range(n, len(lines)) if lines[k].strip()]
    if len(numbers) != declared:
        cut = " (is the file cut?)" if len(numbers) < declared else ""
        raise where.problem(f"Frames: {declared}, but {len(numbers)} rows of values follow{cut}")
    rows = [lines[k].split() for k in numbers]
    for k, row in zip(numbers, rows, strict=True):
        if len(row) != width:
            raise where.field(f"line {k + 1}").error(f"{width} values (the channels of the hierarchy)", str(len(row)))
    if not all(_NUMBER_CHARACTERS.issuperset(lines[k]) for k in numbers):
        _refuse_first_bad(lines, numbers, where)
    try:
        values = np.array([x for row in rows for x in row], dtype=float).reshape(declared, width)
    except ValueError:  # '1e', '+-', '..': characters of numbers, but no number
        _refuse_first_bad(lines, numbers, where)
    if not np.all(np.isfinite(values)):  # '1e999'
        _refuse_first_bad(lines, numbers, where, finite=True)
    return frame_time, values


def _refuse_first_bad(lines: list[str], numbers: list[int], where: Where, *, finite: bool = False) -> None:
    for k in numbers:
        for column, word in enumerate(lines[k].split()):
            if not _CSV_NUMBER.fullmatch(word) or (finite and not np.isfinite(float(word))):
                raise where.field(f"line {k + 1}").error(f"a finite number as value {column + 1}", describe(word))
    raise where.problem("a value is no number")  # pragma: no cover - the callers found one


def parse_bvh(text: str, source: str = "<bvh>") -> BvhData:
    """The content of a BVH file given as text.

    Parameters
    ----------
    text : str
    source : str, default "<bvh>"
        The file's name, for messages.

    Returns
    -------
    BvhData

    Raises
    ------
    FileFormatError
        For anything that is not a complete, well-formed BVH file (module docstring), naming ``source`` and the line.
    """
    where = Where.file(source)
    lines = text.splitlines()
    motion = next((n for n, line in enumerate(lines) if line.split()[:1] == ["MOTION"]), None)
    if motion is None:
        raise where.problem("no MOTION line: not a BVH file, or one cut inside its hierarchy")
    tokens = _Tokens(lines[:motion], where)
    names, parents, offsets, channels = _parse_hierarchy(tokens)
    if lines[motion].split() != ["MOTION"]:
        raise where.field(f"line {motion + 1}").error("MOTION alone on its line", describe(lines[motion].strip()))
    width = sum(len(c) for c in channels)
    frame_time, values = _parse_frames(lines, motion + 1, width, where)
    return BvhData(tuple(names), tuple(parents), np.array(offsets), tuple(channels), frame_time, values, source)


def load_bvh(path: str | os.PathLike) -> BvhData:
    """The content of the BVH file ``path`` (:func:`parse_bvh`; UTF-8, or Latin-1 where it is no UTF-8).

    Raises
    ------
    FileFormatError
        For a file that does not exist or cannot be read, or is no well-formed BVH file.
    """
    source = Path(path)
    if not source.is_file():
        raise FileFormatError(f"{source}: no such file")
    try:
        data = source.read_bytes()
    except OSError as error:
        raise FileFormatError(f"{source}: cannot read it ({error})") from error
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = data.decode("latin-1")  # every byte is a character: names keep whatever they hold
    return parse_bvh(text, str(source))


def read_bvh(path: str | os.PathLike, joint: str, *, every: int = 1) -> Keyframes:
    """A joint's world transforms at the frames of a BVH file, as rigid keyframes (the module's convention).

    Parameters
    ----------
    path : path-like
    joint : str
        The joint's name.
    every : int, default 1
        Keep every ``every``-th frame, from the first.

    Returns
    -------
    Keyframes
        Homogeneous 4×4 matrices [[R, p], [0, 1]]: R the joint frame's rotation in the world (orthonormal to
        rounding), p its origin in the file's units; at times frame index · Frame Time.

    Raises
    ------
    FileFormatError
        For a file that is no well-formed BVH file (naming it), or with fewer than two frames kept.
    InputError
        For a joint the file does not have (naming the closest ones and all it has), or ``every`` < 1.
    """
    every = check_positive_int(every, "every", minimum=1)
    data = load_bvh(path)
    j = data.index(joint)
    kept = np.arange(0, data.values.shape[0], every)
    if kept.size < 2:
        frames = data.values.shape[0]
        raise FileFormatError(
            f"{data.source}: {frames} frame(s){f', every {every}-th: {kept.size}' if every > 1 else ''}; "
            "a motion needs at least 2"
        )
    kept_data = BvhData(
        data.joints, data.parents, data.offsets, data.channels, data.frame_time, data.values[kept], data.source
    )
    return Keyframes(matrices=kept_data.world(j), times=kept * data.frame_time)
