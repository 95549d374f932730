"""Benchmark of the exports' memory and time on long motions (issue #24: bounded memory).

Run ``python benchmarks/bench_export.py`` (``--quick`` for a small motion, as the tests do; ``--json
PATH``, default benchmarks/results_export.json). Prints a table and a targets block (met / MISSED) and
writes them as JSON.

The motion: ``affmotion.interpolate`` through ``random_walk(M)`` keyframes of benchmarks/bench.py (3D,
times 0 … M − 1 s), written as a motion file with its keyframe times. Each case runs
``affmotion export MOTION -o OUT --fps FPS`` (the whole command: sweeps, trajectories and the animated
mesh) in a fresh interpreter and reports that process's peak resident set size (``ru_maxrss``) and its
wall time. The target: 3 000 keyframes at 200 fps (600 000 samples) under 1 GiB for ``.glb`` and
``.usda``. The machine may be shared: times are noisy, peak memory is not.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
from datetime import date
from pathlib import Path

import numpy as np

import affmotion
from affmotion.io import save_motion

sys.path.insert(0, str(Path(__file__).parent))
from bench import random_walk, table

GIB = 2**30
TARGET_BYTES = 1 * GIB

_RUN = """
import json, resource, sys, time
from affmotion.cli import main
started = time.perf_counter()
code = main(["export", sys.argv[1], "-o", sys.argv[2], "--fps", sys.argv[3]])
seconds = time.perf_counter() - started
print(json.dumps({"code": code, "seconds": seconds, "peak_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}))
"""


def one_case(motion: Path, folder: Path, count: int, fps: float, suffix: str) -> dict:
    """One export in a fresh interpreter: its peak RSS (MiB), wall time and file size."""
    out = folder / f"m{count}-{fps:g}{suffix}"
    done = subprocess.run(
        [sys.executable, "-c", _RUN, str(motion), str(out), repr(fps)],
        capture_output=True,
        text=True,
        timeout=3600,
        check=True,
    )
    result = json.loads(done.stdout.strip().splitlines()[-1])
    size = out.stat().st_size
    out.unlink()
    peak = result["peak_kib"] * 1024
    return {
        "keyframes": count,
        "fps": fps,
        "format": suffix,
        "samples": round((count - 1) * fps) + 1,
        "peak MiB": peak / 2**20,
        "seconds": result["seconds"],
        "file MiB": size / 2**20,
        "peak_bytes": peak,
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="60 keyframes only (seconds, for the tests)")
    parser.add_argument(
        "--json", default=str(Path(__file__).with_name("results_export.json")), help="where to write the tables"
    )
    args = parser.parse_args(argv)
    count = 60 if args.quick else 3000
    plan = [(24.0, ".glb"), (24.0, ".usda"), (200.0, ".glb"), (200.0, ".usda"), (200.0, ".usdc")]
    if args.quick:
        plan = [(200.0, ".glb"), (200.0, ".usda")]
    header = (
        f"affmotion {affmotion.__version__} export benchmark, {date.today()}, Python {platform.python_version()}, "
        f"NumPy {np.__version__}, {platform.machine()}, {os.cpu_count()} CPUs"
        + (", --quick" if args.quick else "")
        + "\n"
    )
    print(header)
    with tempfile.TemporaryDirectory() as name:
        folder = Path(name)
        keys = random_walk(count)
        motion = save_motion(affmotion.interpolate(keys), folder / "motion.json", keyframe_times=keys.times)
        records = [one_case(motion, folder, count, fps, suffix) for fps, suffix in plan]
    columns = ["keyframes", "fps", "format", "samples", "peak MiB", "seconds", "file MiB"]
    title = "1. affmotion export: peak resident memory and time, one fresh process each"
    print("\n" + table(title, [(c, c) for c in columns], records))
    targets = []
    for r in records:
        if r["fps"] == 200.0 and r["format"] in (".glb", ".usda"):
            met = r["peak_bytes"] < TARGET_BYTES
            targets.append(
                {
                    "target": f"peak RSS, {r['keyframes']} keyframes at 200 fps to {r['format']}"
                    + (" (quick: 60 keyframes)" if args.quick else ""),
                    "measured": f"{r['peak MiB']:.0f} MiB",
                    "goal": "< 1024 MiB",
                    "status": "met" if met else "MISSED",
                }
            )
    print("\n" + table("Targets", [(c, c) for c in ("target", "measured", "goal", "status")], targets))
    Path(args.json).write_text(
        json.dumps({"header": header, "quick": args.quick, "cases": records, "targets": targets}, indent=1) + "\n"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
