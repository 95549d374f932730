"""The batch benchmark script keeps working (its --quick mode; no timings are asserted)."""

import math

import pytest

pytest.importorskip("distributed")


def test_quick_batch_benchmark_runs_and_writes_its_tables(quick_benchmark):
    stdout, results = quick_benchmark("bench_batch.py")
    for title in ("1. Throughput", "2. Large", "Targets"):
        assert title in stdout
    assert [r["workers"] for r in results["throughput"]] == [0, 1, 2]
    for record in results["throughput"]:
        assert record["wall s"] > 0 and math.isclose(record["files / s"], record["files"] / record["wall s"])
    (big,) = results["large"]
    assert big["outputs written"] == big["files"] == 4
    assert len(big["peak MiB per worker"]) >= 1 and min(big["peak MiB per worker"]) > 10
    assert {t["status"] for t in results["targets"]} == {"n/a (quick)"}
    assert len(results["targets"]) == 3
