"""The rigid-mode benchmark script keeps working (its --quick mode; no timings are asserted)."""

import math

KEYS = {
    "sets": {"M", "step", "spacing", "ours", "RotationSpline", "ratio", "deviation", "ms", "check"},
    "distribution": {"group", "sets", "ratio <= 1", "median", "max", "max deviation"},
    "targets": {"target", "measured", "goal", "status"},
}


def test_quick_rigid_benchmark_runs_and_writes_its_tables(quick_benchmark):
    stdout, results = quick_benchmark("bench_rigid.py")
    for title in ("1. Every set", "2. Distribution", "Targets"):
        assert title in stdout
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
