"""The fitting benchmark script keeps working (its --quick mode; no timings are asserted)."""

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


def test_quick_fit_benchmark_runs_and_writes_its_tables(quick_benchmark):
    stdout, results = quick_benchmark("bench_fit.py")
    for title in ("1. Accuracy", "2. Scaling", "Targets"):
        assert title in stdout
    assert {r["method"] for r in results["cases"]} == METHODS
    for record in results["cases"]:
        assert CASE_KEYS <= set(record)
        assert record["outside / sigma"] > 0
    assert [s["frames"] for s in results["scaling"]] == [1_500, 12_000]
    statuses = {r["status"] for r in results["targets"]}
    assert statuses <= {"met", "MISSED", "n/a (quick)"} and "n/a (quick)" in statuses
    assert len(results["targets"]) == 7
