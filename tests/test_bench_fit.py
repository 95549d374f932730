"""The fitting benchmark script keeps working (its --quick mode; no timings are asserted)."""

import json
import math
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_fit.py"

CASE_KEYS = {
    "case",
    "method",
    "frames",
    "sigma mm",
    "outside mm",
    "outside / sigma",
    "gaps mm",
    "gaps / sigma",
    "gaps, >=3 seen / sigma",
    "omega rad/s",
    "max |AtA-I|",
    "s",
}
METHODS = {"ours", "ours rigid", "(a) Kabsch+Butterworth", "(b) Kabsch+smoothing spline"}


def finite_numbers(value):
    if isinstance(value, dict):
        return all(finite_numbers(v) for v in value.values())
    if isinstance(value, list):
        return all(finite_numbers(v) for v in value)
    return not isinstance(value, float) or math.isfinite(value)


def test_quick_fit_benchmark_runs_and_writes_its_tables(tmp_path):
    out = tmp_path / "results_fit.json"
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    for title in ("1. Accuracy", "2. Scaling", "Targets"):
        assert title in done.stdout
    results = json.loads(out.read_text())
    assert results["quick"] is True and finite_numbers(results)
    assert {r["method"] for r in results["cases"]} == METHODS
    for record in results["cases"]:
        assert CASE_KEYS <= set(record)
        assert record["outside / sigma"] > 0
    assert [s["frames"] for s in results["scaling"]] == [1_500, 12_000]
    statuses = {r["status"] for r in results["targets"]}
    assert statuses <= {"met", "MISSED", "n/a (quick)"} and "n/a (quick)" in statuses
    assert len(results["targets"]) == 7
