"""The batch benchmark script keeps working (its --quick mode; no timings are asserted)."""

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("distributed")

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_batch.py"


def test_quick_batch_benchmark_runs_and_writes_its_tables(tmp_path):
    out = tmp_path / "results.json"
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--json", str(out)], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr
    for title in ("1. Throughput", "2. Large", "Targets"):
        assert title in done.stdout
    results = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"{c} in the results"))
    assert results["quick"] is True
    assert [r["workers"] for r in results["throughput"]] == [0, 1, 2]
    for record in results["throughput"]:
        assert record["wall s"] > 0 and math.isclose(record["files / s"], record["files"] / record["wall s"])
    (big,) = results["large"]
    assert big["outputs written"] == big["files"] == 4
    assert len(big["peak MiB per worker"]) >= 1 and min(big["peak MiB per worker"]) > 10
    assert {t["status"] for t in results["targets"]} == {"n/a (quick)"}
    assert len(results["targets"]) == 3
