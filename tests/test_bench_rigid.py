"""The rigid-mode benchmark script keeps working (its --quick mode; no timings are asserted)."""

import json
import math
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_rigid.py"

KEYS = {
    "sets": {"M", "step", "spacing", "ours", "RotationSpline", "ratio", "deviation", "ms", "check"},
    "distribution": {"group", "sets", "ratio <= 1", "median", "max", "max deviation"},
    "targets": {"target", "measured", "goal", "status"},
}


def test_quick_rigid_benchmark_runs_and_writes_its_tables(tmp_path):
    out = tmp_path / "results_rigid.json"
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    for title in ("1. Every set", "2. Distribution", "Targets"):
        assert title in done.stdout
    results = json.loads(out.read_text())
    assert results["quick"] is True
    for section, keys in KEYS.items():
        assert results[section], section
        for record in results[section]:
            assert keys <= set(record), (section, keys - set(record))
    for record in results["sets"]:
        assert math.isfinite(record["ratio"]) and record["ratio"] > 0
        # the two measurements of ∫|ω̇|² agree: the numbers compared are what they say
        assert record["check"] < 1e-6
        assert record["keyframe error (rigid)"] <= 1e-12
    assert {r["status"] for r in results["targets"]} <= {"met", "MISSED"}
