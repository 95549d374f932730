"""The benchmark script keeps working (its --quick mode; no timings are asserted)."""

TITLES = ("1. Paper-size cases", "2. Scaling", "3. Peers", "4. Floor", "5. Evaluation", "6. Cold start", "Targets")
KEYS = {
    "paper": {"example", "M", "total ms", "slowest Newton solve ms", "Newton its"},
    "scaling": {
        "generator",
        "knots / interval",
        "M",
        "total s",
        "its / stage",
        "ms / it",
        "peak MiB",
        "value / bound",
        "converged",
        "time(10M)/time(M)",
    },
    "peers": {"generator", "M", "unknowns", "ours ms", "our its", "peers", "fastest peer", "speed-up"},
    "floor": {
        "generator",
        "M",
        "unknowns",
        "half band",
        "Gauss-Newton it ms",
        "Newton it ms",
        "cholesky+solve ms",
        "ratio",
    },
    "evaluation": {"method", "frames / s", "µs / frame", "ours / this"},
    "cold start": {"process", "wall s", "numba loaded"},
    "targets": {"target", "measured", "goal", "status"},
}
PEERS = {"L-BFGS-B", "trust-krylov", "Newton-CG", "trust-constr"}


def test_quick_benchmark_runs_and_writes_its_tables(quick_benchmark):
    stdout, results = quick_benchmark("bench.py")
    for title in TITLES:
        assert title in stdout
    for section, keys in KEYS.items():
        assert results[section], section
        for record in results[section]:
            assert keys <= set(record), (section, keys - set(record))
    assert len(results["paper"]) == 7
    assert {r["generator"] for r in results["scaling"]} == {"smooth", "random-walk"}
    assert {r["knots / interval"] for r in results["scaling"]} == {1, 3, "default"}
    for record in results["scaling"]:
        assert record["its / stage"] and all(isinstance(n, int) for n in record["its / stage"])
    for record in results["peers"]:
        assert set(record["peers"]) == PEERS
    assert {r["generator"] for r in results["floor"]} == {"smooth", "random-walk"}
    statuses = {r["status"] for r in results["targets"]}
    assert statuses <= {"met", "MISSED", "n/a (quick)"}
    assert "n/a (quick)" in statuses
