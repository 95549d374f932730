"""Checking a C3D file's header and parameter section in Python, before ``ezc3d`` reads it.

``ezc3d`` trusts the sizes a file declares: a damaged header or parameter can
make it read past its buffers (a segfault) or allocate gigabytes for a small
file. :func:`check_c3d_layout` walks the file the way ``ezc3d`` does and
computes every count ``ezc3d`` will use — points, analog channels and
subframes, frames, parameter dimensions, data start — and refuses, with a
:class:`~affmotion.errors.FileFormatError` naming the file and the field, any
section that would need more bytes than the file holds. What passes is
bounded by the file's size, so ``ezc3d`` can read it without harm.

The C3D format (https://www.c3d.org): 512-byte blocks. The header (block 1):
byte 1 the parameter section's block, byte 2 the key 0x50; 16-bit words 2–10
the number of points, of analog values per frame, the first and last frame,
the interpolation gap, the scale (a float in words 7–8, negative for float
data), the data start block and the analog samples per frame; words 11–12 the
point rate. The parameter section starts with four bytes, the fourth the
processor (84 Intel, 85 DEC, 86 MIPS: byte order and float format), then
groups and parameters, each: name length (signed byte, 0 ends the section),
group id (negative for a group), name, a 16-bit offset to the next entry
(0 for the last); a group then has its description; a parameter its type
(-1 character, 1 byte, 2 16-bit integer, 4 float), number of dimensions,
dimensions (bytes), data and description.

Examples
--------
>>> import tempfile, pathlib, numpy as np
>>> import ezc3d
>>> c3d = ezc3d.c3d()
>>> c3d["parameters"]["POINT"]["RATE"]["value"] = [100.0]
>>> c3d["parameters"]["POINT"]["LABELS"]["value"] = ("A",)
>>> c3d["data"]["points"] = np.ones((4, 1, 10))
>>> path = pathlib.Path(tempfile.mkdtemp()) / "t.c3d"
>>> c3d.write(str(path))
>>> layout = check_c3d_layout(path)
>>> layout.points, layout.frames, layout.rate
(1, 10, 100.0)
"""

from __future__ import annotations

import math
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path

from .._validation import Where
from ..errors import FileFormatError

__all__ = ["C3DLayout", "C3DParameter", "check_c3d_layout"]

BLOCK = 512
_PROCESSORS = {84: "Intel", 85: "DEC", 86: "MIPS"}
_TYPES = {-1: "character", 1: "byte", 2: "integer", 4: "float"}
_WRAP = 2**64  # ezc3d counts frames in size_t: a negative count wraps around
_CHUNK = 1 << 16


@dataclass(frozen=True)
class C3DParameter:
    """One parameter as the file stores it.

    Attributes
    ----------
    type : int
        -1 character, 1 byte, 2 16-bit integer, 4 float.
    dims : tuple of int
        The dimensions as stored (empty for a scalar).
    values : tuple
        Numbers (in storage order), or for characters the raw bytes.
    """

    type: int
    dims: tuple[int, ...]
    values: tuple = ()


@dataclass(frozen=True)
class C3DLayout:
    """What ``ezc3d`` will read from a C3D file, computed as ``ezc3d`` does.

    Attributes
    ----------
    processor : {"Intel", "DEC", "MIPS"}
    points : int
        Points per frame (``POINT:USED``).
    analog_channels, analog_subframes : int
        Analog channels and analog samples per point frame.
    frames : int
        Point frames ``ezc3d`` reads.
    rate : float
        The point rate ``ezc3d`` reports (header or ``POINT:RATE``).
    data_start, frame_bytes, size : int
        Byte offset of the data, bytes per frame, the file's size.
    groups : dict
        Group name → {parameter name → :class:`C3DParameter`}.
    """

    processor: str
    points: int
    analog_channels: int
    analog_subframes: int
    frames: int
    rate: float
    data_start: int
    frame_bytes: int
    size: int
    groups: dict = field(default_factory=dict, repr=False)

    def parameter(self, group: str, name: str) -> C3DParameter | None:
        """The parameter ``group:name``, or None."""
        return self.groups.get(group, {}).get(name)


class _Bytes:
    """The file's bytes, read on demand (the parameter section can lie anywhere)."""

    def __init__(self, path: Path, size: int):
        self.path, self.size, self.data = path, size, b""

    def take(self, start: int, count: int, what: str) -> bytes:
        end = start + count
        if end > self.size:
            raise FileFormatError(
                f"{self.path}: {what} needs bytes {start}–{end - 1}, but the file has {self.size} bytes "
                "(truncated or damaged)"
            )
        if end > len(self.data):
            with open(self.path, "rb") as handle:
                handle.seek(len(self.data))
                self.data += handle.read(max(end - len(self.data), _CHUNK))
        return self.data[start:end]


class _Decoder:
    """Integers and floats in the byte order and float format of one processor type."""

    def __init__(self, processor: str):
        self.processor = processor
        self.order = ">" if processor == "MIPS" else "<"

    def unsigned(self, raw: bytes) -> int:
        return int.from_bytes(raw, "big" if self.order == ">" else "little", signed=False)

    def signed(self, raw: bytes) -> int:
        return int.from_bytes(raw, "big" if self.order == ">" else "little", signed=True)

    def floats(self, raw: bytes) -> tuple[float, ...]:
        if self.processor != "DEC":
            return struct.unpack(f"{self.order}{len(raw) // 4}f", raw)
        out = []
        for i in range(0, len(raw), 4):  # as ezc3d: swap the 16-bit halves, exponent minus one (÷ 4)
            b = raw[i : i + 4]
            out.append(struct.unpack("<f", bytes([b[2], b[3], b[0], (b[1] - 1) & 0xFF if b[1] else 0]))[0])
        return tuple(out)


def _header(source: _Bytes) -> tuple[_Decoder, int, dict[str, float]]:
    """The processor, the parameter section's byte offset and the header fields."""
    if source.size < BLOCK:
        raise FileFormatError(f"{source.path}: {source.size} bytes, shorter than the 512-byte C3D header")
    head = source.take(0, BLOCK, "the header")
    if head[0] == 0:
        raise FileFormatError(
            f"{source.path}: header byte 1 (the parameter section's block) is 0; not a C3D file affmotion reads"
        )
    if head[1] != 0x50:
        raise FileFormatError(f"{source.path}: header byte 2 is 0x{head[1]:02X}, not the C3D key 0x50: not a C3D file")
    start = (head[0] - 1) * BLOCK
    intro = source.take(start, 4, f"the parameter section (block {head[0]} in the header)")
    if intro[3] not in _PROCESSORS:
        raise FileFormatError(
            f"{source.path}: parameter section byte 4 (the processor type) is {intro[3]}, "
            "not 84 (Intel), 85 (DEC) or 86 (MIPS)"
        )
    decode = _Decoder(_PROCESSORS[intro[3]])
    words = [decode.unsigned(head[i : i + 2]) for i in range(0, 24, 2)]
    fields = {
        "points": words[1],
        "analog_values": words[2],
        "first_frame": words[3],
        "last_frame": words[4],
        "scale": decode.floats(head[12:16])[0],
        "data_start": words[8],
        "analog_per_frame": words[9],
        "rate": decode.floats(head[20:24])[0],
    }
    return decode, start + 4, fields


def _walk(source: _Bytes, decode: _Decoder, position: int) -> dict[str, dict[str, C3DParameter]]:
    """The groups and parameters, read entry by entry as ezc3d reads them (entries must follow one another)."""
    names: dict[int, str] = {}
    found: dict[int, dict[str, C3DParameter]] = {}
    while True:
        length = decode.signed(source.take(position, 1, "the parameter section"))
        if length == 0:
            break
        gid = decode.signed(source.take(position + 1, 1, "the parameter section"))
        raw = source.take(position + 2, abs(length), "a parameter name")
        name = raw.split(b"\0")[0].decode("latin-1")
        where = f"{'group' if gid < 0 else 'parameter'} {name!r} at byte {position}"
        offset_at = position + 2 + abs(length)
        offset = decode.unsigned(source.take(offset_at, 2, where))
        if gid < 0:
            end = _description(source, decode, offset_at + 2, where)
            names[-gid] = name
        else:
            parameter, end = _parameter(source, decode, offset_at + 2, where)
            found.setdefault(gid, {})[name] = parameter
        if offset == 0:
            break
        if offset_at + offset != end:
            raise FileFormatError(
                f"{source.path}: the {where} ends at byte {end}, but its offset points to byte {offset_at + offset} "
                "(damaged parameter section)"
            )
        position = end
    groups: dict[str, dict[str, C3DParameter]] = {}
    for gid in sorted(set(names) | set(found)):  # ezc3d looks a group up by name: the first of that name
        groups.setdefault(names.get(gid, ""), found.get(gid, {}))
    return groups


def _description(source: _Bytes, decode: _Decoder, position: int, where: str) -> int:
    length = decode.signed(source.take(position, 1, where))
    if length < 0:
        raise FileFormatError(f"{source.path}: the {where} has a description of {length} characters")
    source.take(position + 1, length, where)
    return position + 1 + length


def _parameter(source: _Bytes, decode: _Decoder, position: int, where: str) -> tuple[C3DParameter, int]:
    kind, ndims = (decode.signed(source.take(position + i, 1, where)) for i in range(2))
    if kind not in _TYPES:
        raise FileFormatError(f"{source.path}: the {where} has type {kind}, not -1, 1, 2 or 4")
    if ndims < 0 or (ndims == 0 and kind == -1):
        raise FileFormatError(f"{source.path}: the {where} has {ndims} dimensions, which ezc3d cannot read")
    dims = tuple(source.take(position + 2, ndims, where))
    count = math.prod(dims)
    data = source.take(position + 2 + ndims, count * abs(kind), f"the data of the {where} (dimensions {dims})")
    if kind == -1:
        values: tuple = (data,)
    elif kind == 4:
        values = decode.floats(data)
    else:
        values = tuple(decode.signed(data[i : i + kind]) for i in range(0, len(data), kind))
    end = _description(source, decode, position + 2 + ndims + len(data), where)
    return C3DParameter(kind, dims, values), end


def _first(path: Path, groups: dict, group: str, name: str, kind: str, default: float) -> float:
    """The first value of a parameter ezc3d reads as ``values…()[0]``; its default when absent."""
    parameter = groups.get(group, {}).get(name)
    if parameter is None:
        return default
    where = Where.file(path).field(f"{group}:{name}")
    stored = _TYPES[parameter.type]
    if (
        parameter.type == -1
        or (kind == "an integer" and parameter.type == 4)
        or (kind == "a float" and parameter.type != 4)
    ):
        raise where.error(kind, f"{stored} data")
    if not parameter.values:
        raise where.error(kind, f"no value ({stored} data of dimensions {parameter.dims})")
    value = parameter.values[0]
    if not math.isfinite(value):
        raise where.error("a finite number", repr(value))
    return value


def _not_negative(path: Path, name: str, value: float, what: str) -> None:
    if value < 0:
        raise Where.file(path).field(name).error(what, repr(value))


def _counts(path: Path, groups: dict, head: dict[str, float]) -> dict[str, float]:
    """Points, analog channels and subframes, frames and rate, as ezc3d's ``updateHeader`` sets them."""
    used = int(_first(path, groups, "POINT", "USED", "an integer", 0))
    channels = int(_first(path, groups, "ANALOG", "USED", "an integer", 0))
    _not_negative(path, "POINT:USED", used, "a number of points (>= 0)")
    _not_negative(path, "ANALOG:USED", channels, "a number of analog channels (>= 0)")
    point_rate = _first(path, groups, "POINT", "RATE", "a float", 0.0)
    analog_rate = _first(path, groups, "ANALOG", "RATE", "a float", 0.0)
    _not_negative(path, "POINT:RATE", point_rate, "a number of frames per second (>= 0)")
    _not_negative(path, "ANALOG:RATE", analog_rate, "a number of samples per second (>= 0)")
    rotations = "ROTATION" in groups
    first = head["first_frame"] - 1 if head["first_frame"] else 0
    last = head["last_frame"] - 1 if head["last_frame"] and head["first_frame"] else head["last_frame"]
    per_frame = head["analog_per_frame"]
    header_frames = (last - first + 1) % _WRAP
    if not (head["points"] or (per_frame and head["analog_values"] // per_frame) or rotations):
        header_frames = 0
    frames = _frame_count(path, groups)
    if frames and frames != header_frames:
        last = frames + first - 1
    rate = head["rate"]
    if not (math.isfinite(rate) and int(point_rate * 1e4) == int(rate * 1e4)):
        rate = rate if point_rate == 0.0 and used else point_rate  # as ezc3d: the header's rate, or POINT:RATE
    if int(point_rate) == 0:
        subframes = 1
    else:
        ratio = analog_rate / point_rate
        if not ratio < _WRAP:
            raise Where.file(path).field("ANALOG:RATE").error("at most 2**64 samples a point frame", f"{ratio!r}")
        subframes = int(ratio)
        if subframes != per_frame and per_frame == 1 and "SHADOW" in groups:
            subframes = 1
    analogs = channels if subframes else 0
    frames = (last - first + 1) % _WRAP if used or analogs or rotations else 0
    return {"points": used, "channels": analogs, "subframes": subframes, "frames": frames, "rate": rate}


def _frame_count(path: Path, groups: dict) -> int:
    """``POINT:FRAMES`` as ezc3d counts it: an integer beyond 32767 is stored as unsigned (a long recording)."""
    frames = int(_first(path, groups, "POINT", "FRAMES", "a number", 0))
    stored = groups.get("POINT", {}).get("FRAMES")
    if frames < 0 and stored is not None and stored.type in (1, 2):
        frames += 1 << (8 * stored.type)
    return frames % _WRAP


def _need_values(path: Path, groups: dict, group: str, base: str, count: int) -> None:
    """``group:base`` (with ``base2``, ``base3``, … after it) holds at least ``count`` values, as ezc3d indexes them."""
    total, i, name = 0, 2, base
    while name in groups.get(group, {}):
        total += len(groups[group][name].values)
        name, i = f"{base}{i}", i + 1
    if total < count:
        raise (
            Where.file(path)
            .field(f"{group}:{base}")
            .error(f"a value for each of the {count} channels (ANALOG:USED)", f"{total} values")
        )


def _check_data(path: Path, groups: dict, head: dict[str, float], counts: dict[str, float], size: int) -> int:
    """Bytes per frame, after checking that every frame ezc3d will read lies in the file."""
    frames = counts["frames"]
    point_scale = _first(path, groups, "POINT", "SCALE", "a float", -1.0) if counts["points"] else -1.0
    _first(path, groups, "ANALOG", "GEN_SCALE", "a float", 1.0)
    if counts["channels"] and frames and "SHADOW" not in groups:
        _need_values(path, groups, "ANALOG", "SCALE", counts["channels"])
        _need_values(path, groups, "ANALOG", "OFFSET", counts["channels"])
    analog_bytes = 4 if head["scale"] < 0 or math.isnan(head["scale"]) else 2
    frame_bytes = counts["points"] * (16 if point_scale < 0 else 8)
    frame_bytes += counts["subframes"] * counts["channels"] * analog_bytes
    if not frames:
        return frame_bytes
    start = (head["data_start"] - 1) * BLOCK
    if frames >= _WRAP // 2:
        raise FileFormatError(
            f"{path}: the last frame ({head['last_frame']} in the header) comes before the first "
            f"({head['first_frame']}); damaged header"
        )
    if head["data_start"] < 1 or start > size:
        raise FileFormatError(
            f"{path}: the data starts at block {head['data_start']} (header word 9), outside the file's "
            f"{math.ceil(size / BLOCK)} blocks"
        )
    complete = (size - start) // frame_bytes if frame_bytes else min(frames, size)  # empty frames: at most one a byte
    if complete < frames:
        raise FileFormatError(
            f"{path}: the file declares {frames} frames of {frame_bytes} bytes from byte {start} "
            f"({counts['points']} points, {counts['channels']} analog channels × {counts['subframes']} samples), "
            f"but holds only {complete} complete frames in its {size} bytes: the file is truncated or its header "
            "is damaged"
        )
    if "ROTATION" in groups:
        _check_rotations(path, groups, counts, size)
    return frame_bytes


def _check_rotations(path: Path, groups: dict, counts: dict[str, float], size: int) -> None:
    """The rotation section (ezc3d's extension) lies in the file too."""
    rotation = groups["ROTATION"]
    used = int(_first(path, groups, "ROTATION", "USED", "an integer", 0))
    block = int(_first(path, groups, "ROTATION", "DATA_START", "an integer", 0))
    if "RATIO" in rotation:
        ratio = _first(path, groups, "ROTATION", "RATIO", "an integer", 0)
    else:
        ratio = _first(path, groups, "ROTATION", "RATE", "a float", 0.0) / counts["rate"] if counts["rate"] else 0
    _not_negative(path, "ROTATION:USED", used, "a number of rotations (>= 0)")
    if not 0 <= ratio < _WRAP:
        raise Where.file(path).field("ROTATION:RATIO").error("a number of rotations a point frame", repr(ratio))
    if block < 1:
        raise Where.file(path).field("ROTATION:DATA_START").error("a block number (>= 1)", repr(block))
    need = (block - 1) * BLOCK + counts["frames"] * int(ratio) * used * 17 * 4
    if int(ratio) * used and need > size:  # nothing is read when there are no rotations
        raise FileFormatError(
            f"{path}: the rotations ({counts['frames']} frames of {used} rotations × {int(ratio)}) need {need} bytes, "
            f"the file has {size}: truncated or damaged"
        )


def check_c3d_layout(path: str | os.PathLike) -> C3DLayout:
    """Check a C3D file's header and parameter section against its size, as ``ezc3d`` will read them.

    Parameters
    ----------
    path : path-like

    Returns
    -------
    C3DLayout
        The counts ``ezc3d`` will use.

    Raises
    ------
    FileFormatError
        Naming the file and the field, for a file that is no C3D, a parameter whose
        dimensions run past the end of the file or that ``ezc3d`` would misread, a
        count that is negative or impossible, or data that would need more bytes
        than the file holds (truncated or damaged).
    """
    source = Path(path)
    size = source.stat().st_size
    reader = _Bytes(source, size)
    decode, position, head = _header(reader)
    groups = _walk(reader, decode, position)
    counts = _counts(source, groups, head)
    frame_bytes = _check_data(source, groups, head, counts, size)
    return C3DLayout(
        processor=decode.processor,
        points=int(counts["points"]),
        analog_channels=int(counts["channels"]),
        analog_subframes=int(counts["subframes"]),
        frames=int(counts["frames"]),
        rate=float(counts["rate"]),
        data_start=(head["data_start"] - 1) * BLOCK,
        frame_bytes=frame_bytes,
        size=size,
        groups=groups,
    )
