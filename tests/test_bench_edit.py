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
