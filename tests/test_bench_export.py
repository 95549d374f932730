"""The export benchmark keeps working (--quick), and a long motion exports in bounded memory (a fresh process)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def test_quick_export_benchmark_runs_and_writes_its_tables(quick_benchmark):
    pytest.importorskip("pygltflib")
    pytest.importorskip("pxr.Usd")
    stdout, results = quick_benchmark("bench_export.py")
    assert "1. affmotion export" in stdout and "Targets" in stdout
    assert {(c["format"], c["fps"]) for c in results["cases"]} == {(".glb", 200.0), (".usda", 200.0)}
    for case in results["cases"]:
        assert case["samples"] == 59 * 200 + 1 and case["peak MiB"] > 0 and case["file MiB"] > 0
    assert {t["status"] for t in results["targets"]} <= {"met", "MISSED"}


def test_3000_keyframes_export_to_usd_in_bounded_memory(tmp_path):
    # 3 000 keyframes at 24 fps: 72 000 samples. Finding each sample's nearest keyframe through an F × K table
    # (as before) alone took 3.4 GB; sampled and written in chunks the whole export stays near 200 MiB here.
    pytest.importorskip("pxr.Usd")
    code = f"""
import json, resource, sys
sys.path.insert(0, {str(BENCHMARKS)!r})
from bench import random_walk
import affmotion
from affmotion.io import save_motion
from affmotion.cli import main
keys = random_walk(3000)
save_motion(affmotion.interpolate(keys), sys.argv[1] + "/m.json", keyframe_times=keys.times)
code = main(["export", sys.argv[1] + "/m.json", "-o", sys.argv[1] + "/m.usda"])
print(json.dumps({{"code": code, "peak_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}}))
"""
    done = subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["code"] == 0
    assert result["peak_kib"] < 600 * 1024, f"peak {result['peak_kib'] / 1024:.0f} MiB"
    assert (tmp_path / "m.usda").stat().st_size > 10 * 2**20  # the whole animation is there
