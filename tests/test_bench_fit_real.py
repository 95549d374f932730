"""The real-recordings fitting benchmark keeps working (its --quick mode; no result is asserted but its shape)."""

from pathlib import Path

import pytest

REALDATA = Path(__file__).resolve().parents[1].parent / "shared" / "realdata"


@pytest.mark.skipif(not (REALDATA / "Vicon.c3d").exists(), reason="needs ../shared/realdata")
def test_quick_real_fit_benchmark_runs_and_writes_its_tables(quick_benchmark):
    stdout, results = quick_benchmark("bench_fit_real.py")
    for title in ("1. Held-out prediction error", "2. Smoothness", "Targets"):
        assert title in stdout
    protocols = {(r["cluster"], r["protocol"]) for r in results["held_out"]}
    assert ("Vicon pelvis", "runs") in protocols and ("Qualisys thigh", "blackout 40") in protocols
    for row in results["held_out"]:
        assert "error" in row or row["hidden samples"] > 0
    assert {r["status"] for r in results["targets"]} <= {"met", "MISSED"}
