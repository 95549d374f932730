"""Damaged, truncated and odd motion-capture files: refused with a FileFormatError naming the file, never a crash.

Unit tests write a small valid C3D with ezc3d and corrupt its bytes; the robustness test cuts and
byte-flips the real recordings (read by path, skipped when absent) and reads each copy in a
subprocess with a memory limit and a timeout, so that a segfault or a huge allocation fails the
test instead of killing pytest.
"""

from __future__ import annotations

import json
import os
import resource
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from affmotion import FileFormatError, InputError
from affmotion.io.c3d_header import check_c3d_layout
from affmotion.io.labels import suggestions
from affmotion.io.mocap import read_c3d, read_markers_csv

ezc3d = pytest.importorskip("ezc3d")

# Beside the repository (CI clones it next to shared/); AFFMOTION_REALDATA points elsewhere (a worktree).
REALDATA = Path(
    os.environ.get("AFFMOTION_REALDATA", Path(__file__).resolve().parents[1].parent / "shared" / "realdata")
)
REAL_C3D = ("Vicon.c3d", "BTS.c3d", "Qualisys.c3d")
LABELS = ("RASI", "LASI", "RPSI", "LPSI")


def write_c3d(path, frames=20, labels=LABELS, rate=100.0, analogs=0):
    """A valid C3D written by ezc3d: a slowly moving cluster (millimetres), optionally analog channels at 10×."""
    c3d = ezc3d.c3d()
    c3d["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    points = np.ones((4, len(labels), frames))
    points[:3] = np.arange(frames)[None, None, :] + np.arange(len(labels))[None, :, None]
    c3d["data"]["points"] = points
    if analogs:
        c3d["parameters"]["ANALOG"]["RATE"]["value"] = [10 * rate]
        c3d["parameters"]["ANALOG"]["LABELS"]["value"] = tuple(f"F{i}" for i in range(analogs))
        c3d["parameters"]["ANALOG"]["USED"]["value"] = [analogs]
        c3d["data"]["analogs"] = np.ones((1, analogs, 10 * frames))
    c3d.write(str(path))
    return path


def entries(data: bytes) -> dict[tuple[str, str], int]:
    """(group, parameter) → byte offset of the parameter's type byte, by a walk of the parameter section."""
    position, groups, found = (data[0] - 1) * 512 + 4, {}, {}
    while data[position]:
        length = abs(struct.unpack("b", data[position : position + 1])[0])
        gid = struct.unpack("b", data[position + 1 : position + 2])[0]
        name = data[position + 2 : position + 2 + length].decode()
        offset_at = position + 2 + length
        offset = struct.unpack("<H", data[offset_at : offset_at + 2])[0]
        if gid < 0:
            groups[-gid] = name
        else:
            found[(gid, name)] = offset_at + 2
        if offset == 0:
            break
        position = offset_at + offset
    return {(groups[g], n): at for (g, n), at in found.items()}


def patched(path, edits, name="bad.c3d"):
    """A copy of the file with ``edits`` ({offset: bytes}) applied."""
    data = bytearray(Path(path).read_bytes())
    for at, raw in edits.items():
        data[at : at + len(raw)] = raw
    out = Path(path).with_name(name)
    out.write_bytes(bytes(data))
    return out


def value_at(data: bytes, group: str, name: str) -> int:
    """Byte offset of the first value of a parameter."""
    at = entries(data)[(group, name)]
    return at + 2 + data[at + 1]


# --- what a damaged C3D says ------------------------------------------------------------------


def test_a_truncated_c3d_is_refused_with_the_frame_counts(tmp_path):
    good = write_c3d(tmp_path / "trial.c3d", frames=300)
    data = good.read_bytes()
    cut = tmp_path / "cut.c3d"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(FileFormatError, match=r"cut\.c3d: .*declares 300 frames.*only \d+ complete frames.*truncated"):
        read_c3d(cut)
    layout = check_c3d_layout(good)
    cut.write_bytes(data[: layout.data_start + 299 * layout.frame_bytes + 5])  # the last frame incomplete
    with pytest.raises(FileFormatError, match="holds only 299 complete frames"):
        read_c3d(cut)
    assert read_c3d(good).markers.shape == (300, 4, 3)


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        ({1: b"\x51"}, r"header byte 2 is 0x51, not the C3D key 0x50"),
        ({0: b"\x00"}, r"header byte 1 .* is 0"),
        ({0: b"\x60"}, r"the parameter section \(block 96 in the header\) needs bytes"),
        (
            {512 + 3: b"\x20"},
            r"parameter section byte 4 \(the processor type\) is 32, not 84 \(Intel\), 85 \(DEC\) or 86 \(MIPS\)",
        ),
    ],
)
def test_a_damaged_header_is_refused(tmp_path, edit, message):
    good = write_c3d(tmp_path / "trial.c3d")
    bad = patched(good, edit)
    with pytest.raises(FileFormatError, match=r"bad\.c3d: " + message):
        read_c3d(bad)


def test_a_long_recording_reads_as_before(tmp_path):
    # beyond 32767 frames, POINT:FRAMES is stored as an unsigned 16-bit integer (40000 = 0x9C40)
    data = read_c3d(write_c3d(tmp_path / "long.c3d", frames=40000, labels=("A",)))
    assert data.markers.shape == (40000, 1, 3) and data.times[-1] == 399.99


def test_a_short_file_is_refused(tmp_path):
    (tmp_path / "tiny.c3d").write_bytes(b"\x02\x50" + bytes(100))
    with pytest.raises(FileFormatError, match=r"tiny\.c3d: 102 bytes, shorter than the 512-byte C3D header"):
        read_c3d(tmp_path / "tiny.c3d")


def test_damaged_parameters_are_refused_before_ezc3d_reads_them(tmp_path):
    good = write_c3d(tmp_path / "trial.c3d")
    data = good.read_bytes()
    at = entries(data)[("POINT", "LABELS")]  # type -1, 2 dimensions (label length, count)
    cases = {
        "has type 3, not -1, 1, 2 or 4": {at: b"\x03"},
        "has -2 dimensions": {at + 1: b"\xfe"},
        "has 0 dimensions, which ezc3d cannot read": {at + 1: b"\x00"},
    }
    for message, edit in cases.items():
        with pytest.raises(FileFormatError, match=r"bad\.c3d: the parameter 'LABELS' at byte \d+ " + message):
            read_c3d(patched(good, edit))
    with pytest.raises(
        FileFormatError, match=r"the data of the parameter 'LABELS' .*\(dimensions \(255, 255\)\) needs"
    ):
        read_c3d(patched(good, {at + 2: b"\xff\xff"}))
    # the description length after the data, made negative
    desc = at + 2 + 2 + data[at + 2] * data[at + 3]
    with pytest.raises(FileFormatError, match="a description of -1 characters"):
        read_c3d(patched(good, {desc: b"\xff"}))
    # the offset to the next entry, pointing elsewhere than where the entry ends
    offset_at = at - 2
    offset = struct.unpack("<H", data[offset_at : offset_at + 2])[0]
    with pytest.raises(FileFormatError, match="its offset points to byte .*damaged parameter section"):
        read_c3d(patched(good, {offset_at: struct.pack("<H", offset + 7)}))


def test_impossible_counts_are_refused(tmp_path):
    good = write_c3d(tmp_path / "trial.c3d", analogs=2)
    data = good.read_bytes()
    used = value_at(data, "POINT", "USED")
    with pytest.raises(FileFormatError, match=r"bad\.c3d: POINT:USED: expected a number of points \(>= 0\), got -3\."):
        read_c3d(patched(good, {used: struct.pack("<h", -3)}))
    with pytest.raises(FileFormatError, match=r"bad\.c3d: the file declares 20 frames .*5000 points"):
        read_c3d(patched(good, {used: struct.pack("<h", 5000)}))
    frames = value_at(data, "POINT", "FRAMES")
    with pytest.raises(FileFormatError, match="declares 30000 frames"):
        read_c3d(patched(good, {frames: struct.pack("<h", 30000)}))
    rate = value_at(data, "ANALOG", "RATE")
    with pytest.raises(FileFormatError, match=r"declares 20 frames .*2 analog channels × 10000000 samples"):
        read_c3d(patched(good, {rate: struct.pack("<f", 1e9)}))
    with pytest.raises(FileFormatError, match=r"bad\.c3d: ANALOG:RATE: expected a finite number, got nan\."):
        read_c3d(patched(good, {rate: struct.pack("<f", float("nan"))}))
    channels = value_at(data, "ANALOG", "USED")
    with pytest.raises(
        FileFormatError,
        match=r"bad\.c3d: ANALOG:SCALE: expected a value for each of the 3 channels \(ANALOG:USED\), got 2 values",
    ):
        read_c3d(patched(good, {channels: struct.pack("<h", 3)}))
    with pytest.raises(FileFormatError, match=r"the data starts at block 0 \(header word 9\)"):
        read_c3d(patched(good, {16: struct.pack("<H", 0)}))
    with pytest.raises(FileFormatError, match=r"last frame \(1 in the header\) comes before the first \(3\)"):
        read_c3d(patched(good, {6: struct.pack("<H", 3), 8: struct.pack("<H", 1), frames: struct.pack("<h", 0)}))


@pytest.mark.parametrize("value", [0.0, float("nan"), float("inf")])
@pytest.mark.parametrize("header", [False, True])
def test_a_point_rate_that_is_not_positive_is_refused(tmp_path, value, header):
    good = write_c3d(tmp_path / "trial.c3d")
    rate = value_at(good.read_bytes(), "POINT", "RATE")
    edits = {rate: struct.pack("<f", value)} | ({20: struct.pack("<f", value)} if header else {})
    bad = patched(good, edits)  # POINT:RATE alone, or with the header's rate
    with pytest.raises(
        FileFormatError,
        match=r"bad\.c3d: POINT:RATE: expected (a positive number of frames per second|a finite number), got ",
    ):
        read_c3d(bad)
    header_only = patched(good, {20: struct.pack("<f", value)}, "header.c3d")
    assert read_c3d(header_only).times[1] == 0.01  # POINT:RATE rules, as in ezc3d


def test_a_file_without_points_says_so(tmp_path):
    for analogs, name in ((0, "empty.c3d"), (2, "plates.c3d")):
        c3d = ezc3d.c3d()
        c3d["parameters"]["POINT"]["RATE"]["value"] = [100.0]
        c3d["data"]["points"] = np.zeros((4, 0, 10))
        if analogs:
            c3d["parameters"]["ANALOG"]["RATE"]["value"] = [1000.0]
            c3d["parameters"]["ANALOG"]["LABELS"]["value"] = ("Fx", "Fy")
            c3d["parameters"]["ANALOG"]["USED"]["value"] = [analogs]
            c3d["data"]["analogs"] = np.ones((1, analogs, 100))
        c3d.write(str(tmp_path / name))
    with pytest.raises(FileFormatError, match=r"empty\.c3d: the file has no marker points \(POINT:USED is 0\)$"):
        read_c3d(tmp_path / "empty.c3d")
    with pytest.raises(FileFormatError, match=r"plates\.c3d: the file has no marker points.*2 analog channels"):
        read_c3d(tmp_path / "plates.c3d")


def test_labels_across_subject_prefixes_and_duplicates(tmp_path):
    prefixed = ("Daphnee:ASISr", "Daphnee:ASISl", "boite:avant", "Daphnee:PSISr")
    good = write_c3d(tmp_path / "vicon.c3d", labels=prefixed)
    with pytest.raises(
        InputError, match=r"No marker labelled 'ASISr' \(did you mean Daphnee:ASISr, .*\?\) in .*vicon\.c3d"
    ):
        read_c3d(good, ["ASISr"])
    with pytest.raises(InputError, match=r"asked for twice in .*vicon\.c3d: 'Daphnee:ASISr'"):
        read_c3d(good, ["Daphnee:ASISr", "boite:avant", "Daphnee:ASISr"])
    assert read_c3d(good, ["boite:avant"]).labels == ("boite:avant",)
    twice = write_c3d(tmp_path / "twice.c3d", labels=("A", "B", "A"))
    with pytest.raises(FileFormatError, match=r"twice\.c3d: POINT:LABELS names more than one point 'A'"):
        read_c3d(twice)
    assert suggestions("asisr", prefixed)[0] == "Daphnee:ASISr"


def test_fewer_labels_than_points_is_refused(tmp_path):
    good = write_c3d(tmp_path / "trial.c3d")
    at = entries(good.read_bytes())[("POINT", "LABELS")]
    # LABELS dimensions (4, 4) → (8, 2): the same bytes read as 2 labels of 8 characters, for 4 points
    with pytest.raises(
        FileFormatError, match=r"bad\.c3d: POINT:LABELS: expected a label for each of the 4 points, got 2"
    ):
        read_c3d(patched(good, {at + 2: b"\x08\x02"}))


def test_duplicate_csv_columns_are_refused(tmp_path):
    (tmp_path / "twice.csv").write_text("time,A_x,A_y,A_z,A.x\n0,1,2,3,4\n")
    with pytest.raises(FileFormatError, match=r"twice\.csv: columns 'A_x' and 'A\.x' both give marker 'A''s x"):
        read_markers_csv(tmp_path / "twice.csv")
    (tmp_path / "times.csv").write_text("time,A_x,A_y,A_z,t\n0,1,2,3,4\n")
    with pytest.raises(FileFormatError, match=r"times\.csv: two time columns, 'time' and 't'"):
        read_markers_csv(tmp_path / "times.csv")
    (tmp_path / "ok.csv").write_text("time,A_x,A_y,A_z\n0,1,2,3\n")
    with pytest.raises(InputError, match=r"No marker labelled 'a' \(did you mean A\?\) in .*ok\.csv"):
        read_markers_csv(tmp_path / "ok.csv", ["a"])


def test_the_layout_of_a_written_file(tmp_path):
    layout = check_c3d_layout(write_c3d(tmp_path / "trial.c3d", frames=30, analogs=3))
    assert (layout.points, layout.frames, layout.rate) == (4, 30, 100.0)
    assert (layout.analog_channels, layout.analog_subframes, layout.processor) == (3, 10, "Intel")
    assert layout.data_start + layout.frames * layout.frame_bytes <= layout.size
    assert layout.parameter("POINT", "USED").values == (4,)


# --- the real recordings: cut and byte-flipped copies, each read in a subprocess ---------------------

_CHILD = r"""
import json, resource, sys, time
from pathlib import Path
from affmotion.errors import FileFormatError
from affmotion.io.mocap import read_c3d
work = Path(sys.argv[1])
for line in sys.stdin:
    case = json.loads(line)
    data = bytearray(Path(case["source"]).read_bytes())
    if "cut" in case:
        data = data[: case["cut"]]
    for at, value in case.get("flips", []):
        data[at] = value
    target = work / "case.c3d"
    target.write_bytes(bytes(data))
    print("START", case["name"], flush=True)
    start = time.perf_counter()
    try:
        read_c3d(target)
        outcome = "read"
    except FileFormatError as error:
        outcome = "refused" if str(target) in str(error) else "unnamed: " + str(error)
    except Exception as error:
        outcome = f"other {type(error).__name__}: {error}"
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print("DONE", json.dumps([outcome, time.perf_counter() - start, peak]), flush=True)
"""

_LIMIT = 1 << 30  # 1 GiB of address space for the reading process


def _limit_memory():
    resource.setrlimit(resource.RLIMIT_AS, (_LIMIT, _LIMIT))


def _read_in_subprocesses(cases, work, timeout=120):
    """Run the cases in as few subprocesses as crashes allow: name → (outcome, seconds, peak KiB)."""
    results, pending = {}, list(cases)
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[1] / "src"), OPENBLAS_NUM_THREADS="1")
    while pending:
        text = "".join(json.dumps(c) + "\n" for c in pending)
        try:
            run = subprocess.run(
                [sys.executable, "-c", _CHILD, str(work)],
                input=text,
                capture_output=True,
                text=True,
                timeout=timeout,
                preexec_fn=_limit_memory,
                env=env,
            )
            out, ending = run.stdout, f"crashed (exit {run.returncode}): {run.stderr[-300:]}"
        except subprocess.TimeoutExpired as expired:
            out = expired.stdout.decode() if isinstance(expired.stdout, bytes) else expired.stdout or ""
            ending = f"timed out after {timeout} s"
        started = None
        for line in out.splitlines():
            if line.startswith("START "):
                started = line[6:]
            elif line.startswith("DONE ") and started is not None:
                results[started] = tuple(json.loads(line[5:]))
                started = None
        done = {c["name"] for c in pending if c["name"] in results}
        if started is None and len(done) < len(pending):
            started = next(c["name"] for c in pending if c["name"] not in results)  # died before starting
        if started is not None:
            results[started] = (ending, float("nan"), 0)
        pending = [c for c in pending if c["name"] not in results]
    return results


def _cases(path: Path):
    size = path.stat().st_size
    rng = np.random.default_rng(20261220)
    cases = [{"name": f"{path.name} cut at {k}/10", "source": str(path), "cut": size * k // 10} for k in range(10)]
    for i in range(30):
        at = rng.choice(1024, size=8, replace=False)
        xor = rng.integers(1, 256, size=8)
        data = path.read_bytes()[:1024]
        flips = [[int(a), int(data[a] ^ x)] for a, x in zip(at, xor)]
        cases.append({"name": f"{path.name} flip {i}", "source": str(path), "flips": flips})
    return cases


@pytest.mark.skipif(not all((REALDATA / n).is_file() for n in REAL_C3D), reason="the real recordings are absent")
def test_cut_and_flipped_real_c3d_files_read_or_are_refused(tmp_path):
    cases = [case for name in REAL_C3D for case in _cases(REALDATA / name)]
    results = _read_in_subprocesses(cases, tmp_path)
    bad = {name: r[0] for name, r in results.items() if r[0] not in ("read", "refused")}
    assert not bad, bad
    assert len(results) == len(cases) == 120
    for name in REAL_C3D:
        whole = [r for n, r in results.items() if n.startswith(name) and "cut" in n]
        assert [r[0] for r in whole] == ["refused"] * 10  # every cut, also at 0/10, is refused
    peak = max(r[2] for r in results.values())
    assert peak < 1 << 20  # KiB: well below the 1 GiB limit
    assert max(r[1] for r in results.values()) < 10


def test_dec_and_mips_numbers_are_decoded_as_ezc3d_does():
    from affmotion.io.c3d_header import _Decoder

    ieee = struct.pack("<2f", 100.0, -0.01)
    dec = b"".join(bytes([b[2], b[3] + 1, b[0], b[1]]) for b in (ieee[:4], ieee[4:]))  # ezc3d's conversion, inverted
    assert _Decoder("DEC").floats(dec) == struct.unpack("<2f", ieee)
    assert _Decoder("MIPS").floats(struct.pack(">f", 2.5)) == (2.5,)
    assert _Decoder("MIPS").signed(struct.pack(">h", -3)) == -3 and _Decoder("DEC").unsigned(b"\x01\x02") == 513
