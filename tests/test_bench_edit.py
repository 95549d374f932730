"""The editing benchmark script keeps working (its --quick mode; no timings are asserted, but the
exactness targets are: every moved motion meets its keyframes and converged)."""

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


def test_quick_editing_benchmark_runs_and_writes_its_tables(quick_benchmark):
    stdout, results = quick_benchmark("bench_edit.py")
    for title in ("1. Move", "2. Structural edits", "Targets"):
        assert title in stdout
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
    # Section 3 (issue #23): window moves on many keyframes (M = 200 with --quick), settled to the optimum.
    assert "3. Many keyframes" in stdout
    assert [(r["d"], r["M"]) for r in results["long"]] == [(2, 200), (3, 200)]
    for record in results["long"]:
        assert record["converged"] is True and record["keyframe error"] <= 1e-11
        assert record["value diff max"] <= 1e-9
    assert statuses["M=200 2D move median ms"] == "n/a (quick)"
    assert statuses["M=200 3D settled no worse than a full move"] == "met"
