"""The benchmark script keeps working (its --quick mode; no timings are asserted)."""

import json
import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench.py"


def test_quick_benchmark_runs_and_writes_its_tables(tmp_path):
    out = tmp_path / "results.json"
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--json", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    for title in ("1. Paper-size cases", "2. Scaling", "3. Peers", "4. Floor", "5. Evaluation"):
        assert title in done.stdout
    results = json.loads(out.read_text())
    assert {"paper", "scaling", "peers", "floor", "evaluation"} <= set(results)
    assert len(results["paper"]) == 7
