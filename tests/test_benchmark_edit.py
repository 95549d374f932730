"""The editing benchmark script keeps working (its --quick mode; no timings are asserted, but the
exactness targets are: every moved motion meets its keyframes and converged)."""

import json
import math
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_edit.py"
MOVE_KEYS = {
    "example",
    "moves",
    "median ms",
    "p99 ms",
    "max ms",
    "its median",
    "its max",
    "converged",
    "keyframe error",
}


def finite_numbers(value):
    if isinstance(value, dict):
        return all(finite_numbers(v) for v in value.values())
    if isinstance(value, list):
        return all(finite_numbers(v) for v in value)
    return not isinstance(value, float) or math.isfinite(value)


def test_quick_editing_benchmark_runs_and_writes_its_tables(tmp_path):
    out = tmp_path / "results_edit.json"
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    for title in ("1. Move", "2. Structural edits", "Targets"):
        assert title in done.stdout
    results = json.loads(out.read_text())
    assert results["quick"] is True
    assert finite_numbers(results)
    assert [r["example"] for r in results["move"]] == ["fig3", "fig4", "fig6", "fig7"]
    for record in results["move"]:
        assert MOVE_KEYS <= set(record)
        assert record["converged"] is True
        assert record["keyframe error"] <= 1e-12
    for record in results["structural"]:
        assert record["converged"] is True
    statuses = {r["target"]: r["status"] for r in results["targets"]}
    assert set(statuses.values()) <= {"met", "MISSED", "n/a (quick)"}
    assert statuses["fig3 move median ms"] == "n/a (quick)"
    assert statuses["fig4 keyframe error"] == "met"
