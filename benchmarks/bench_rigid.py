"""Benchmark of the rigid mode against SciPy's RotationSpline on random rigid keyframes (issue #16).

Run ``python benchmarks/bench_rigid.py`` (``--quick`` for a few sets, as CI
does; ``--json PATH``, default benchmarks/results_rigid.json). Prints tables
and a targets block (met / MISSED) and writes them as JSON.

The true optimum: ∫ |ω̇|² of the Riemannian cubic through the keyframes with free ends (the least over
all rotation curves), computed independently by multiple shooting (``riemannian_cubic.py``); ``ours /
optimum`` can be no less than 1. Table 3 times the rigid mode beside RotationSpline at M = 6, 100, 500.

Keyframes: the issue's generator — rotation vectors a random walk (steps of
``step`` rad in uniformly random directions), translations Gaussian, times
0…5, uniform or random spacing (interval lengths uniform in [0.5, 1.5],
scaled to 0…5). The grid: M = 6, 10, 14, 20 keyframes × steps 0.35, 0.7,
1.05 rad × both spacings, ``SEEDS`` sets each (one set per cell of a smaller
grid with ``--quick``).

For every set: ``minimize_distortion(keys, rigid=True)`` (our polynomial
motion and its rigid projection) and ``baselines.rotation_spline(keys)``
(SciPy's RotationSpline, cubic translation). The angular-acceleration energy
∫ |ω̇|² dt of both rigid motions is measured the same way, independently of
the objective we optimise: :func:`affmotion.analysis.measures.angular_acceleration_energy`
(adaptive Gauss–Kronrod to 1e-10 of ω̇ from the rigid motion's analytic first
and second derivatives; for RotationSpline those are SciPy's angular rate and
acceleration). As a cross-check, ``check`` recomputes both by a fixed
composite Gauss rule (16 nodes on 8 parts of every piece): RotationSpline's
straight from ``RotationSpline(t, 2)``, ours from the polar factor's U, U',
U'' (Ω̇ = UᵀU'' − Ω²); the table gives the larger relative difference.
``deviation`` is max ‖A(t)ᵀA(t) − I‖₂ of our polynomial motion over 20 001
equally spaced parameters. Times are the median of three runs of the whole
rigid mode (one with ``--quick``); the machine may be shared: expect noise.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np
import scipy
from scipy.spatial.transform import Rotation, RotationSpline
from threadpoolctl import threadpool_limits

import affmotion
from affmotion import Keyframes, minimize_distortion, rigidify
from affmotion.analysis.baselines import rotation_spline
from affmotion.analysis.measures import angular_acceleration_energy
from riemannian_cubic import riemannian_cubic  # beside this script

COUNTS = (6, 10, 14, 20)
STEPS = (0.35, 0.7, 1.05)
SPACINGS = ("uniform", "random")
SEEDS = 5


def rigid_keyframes(seed: int, count: int, step: float, spacing: str) -> Keyframes:
    """The issue's random rigid keyframes."""
    rng = np.random.default_rng([seed, count, int(1000 * step), SPACINGS.index(spacing)])
    directions = rng.normal(size=(count - 1, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    rotvecs = np.concatenate([np.zeros((1, 3)), np.cumsum(step * directions, axis=0)])
    if spacing == "uniform":
        times = np.linspace(0.0, 5.0, count)
    else:
        times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 1.5, count - 1))])
        times *= 5.0 / times[-1]
        times[-1] = 5.0
    return Keyframes(
        linear=Rotation.from_rotvec(rotvecs).as_matrix(), translation=rng.normal(size=(count, 3)), times=times
    )


def _composite_gauss(breaks: np.ndarray, parts: int = 8, nodes: int = 16) -> tuple[np.ndarray, np.ndarray]:
    x, w = np.polynomial.legendre.leggauss(nodes)
    edges = np.unique(np.concatenate([np.linspace(a, b, parts + 1) for a, b in zip(breaks[:-1], breaks[1:])]))
    lo, hi = edges[:-1, None], edges[1:, None]
    return (lo + (hi - lo) * (x + 1) / 2).ravel(), ((hi - lo) / 2 * w).ravel()


def check_rotation_spline(keys: Keyframes) -> float:
    """∫ |ω̇|² of SciPy's RotationSpline straight from its angular acceleration."""
    spline = RotationSpline(keys.times, Rotation.from_matrix(keys.linear))
    t, w = _composite_gauss(keys.times)
    return float(np.sum(w * np.sum(spline(t, 2) ** 2, axis=1)))


def check_ours(motion) -> float:
    """∫ |ω̇|² of the polar factor of our motion, Ω̇ = UᵀU'' − Ω² written out here."""
    rigid = rigidify(motion)
    t, w = _composite_gauss(motion.breakpoints)
    u, u1, u2 = rigid.linear(t), rigid.linear(t, 1), rigid.linear(t, 2)
    ut = np.swapaxes(u, 1, 2)
    omega = ut @ u1
    alpha = ut @ u2 - omega @ omega
    return float(np.sum(w * (alpha[:, 2, 1] ** 2 + alpha[:, 0, 2] ** 2 + alpha[:, 1, 0] ** 2)))


def one_set(seed: int, count: int, step: float, spacing: str, repeats: int) -> dict:
    keys = rigid_keyframes(seed, count, step, spacing)
    seconds = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = minimize_distortion(keys, rigid=True)
        seconds.append(time.perf_counter() - start)
    baseline = rotation_spline(keys)
    ours = angular_acceleration_energy(result.rigid_motion)
    theirs = angular_acceleration_energy(baseline)
    optimum = riemannian_cubic(keys.linear, keys.times, steps=128)
    check = max(abs(check_ours(result.motion) / ours - 1), abs(check_rotation_spline(keys) / theirs - 1))
    a = result.motion.linear(np.linspace(0.0, 5.0, 20001))
    deviation = float(np.abs(np.linalg.svd(a, compute_uv=False) ** 2 - 1).max())
    return {
        "M": count,
        "step": step,
        "spacing": spacing,
        "seed": seed,
        "ours": ours,
        "RotationSpline": theirs,
        "ratio": ours / theirs,
        "optimum": optimum.energy,
        "ours / optimum": ours / optimum.energy,
        "RotationSpline / optimum": theirs / optimum.energy,
        "shooting residual": optimum.residual,
        "deviation": deviation,
        "keyframe error (polynomial)": float(np.abs(result.motion(keys.times) - keys.matrices).max()),
        "keyframe error (rigid)": float(np.abs(result.rigid_motion(keys.times) - keys.matrices).max()),
        "keyframe error (RotationSpline)": float(np.abs(baseline(keys.times) - keys.matrices).max()),
        "check": check,
        "ms": statistics.median(seconds) * 1e3,
        "Newton its": sum(s.iterations for s in result.stages),
        "final weight": result.stages[-1].action.removeprefix("rigid weight "),
    }


def cell(value) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)):
        return str(value)
    return f"{value:.6g}"


def table(title: str, columns: list[str], records: list[dict]) -> str:
    cells = [columns] + [[cell(r[c]) for c in columns] for r in records]
    widths = [max(len(row[i]) for row in cells) for i in range(len(columns))]
    return "\n".join([title] + ["  ".join(c.rjust(w) for c, w in zip(row, widths)) for row in cells])


def summary(records: list[dict], key: str) -> dict:
    ratios = np.array([r["ratio"] for r in records])
    return {
        key: "all" if key == "all" else records[0][key],
        "sets": len(records),
        "ratio <= 1": float(np.mean(ratios <= 1.0)),
        "median": float(np.median(ratios)),
        "p10": float(np.percentile(ratios, 10)),
        "p90": float(np.percentile(ratios, 90)),
        "max": float(ratios.max()),
        "max deviation": max(r["deviation"] for r in records),
        "median ms": float(np.median([r["ms"] for r in records])),
    }


def timing(counts: tuple[int, ...], repeats: int) -> list[dict]:
    """Table 3: the rigid mode's time beside RotationSpline's (keyframes and rotations made beforehand)."""
    records = []
    for count in counts:
        keys = rigid_keyframes(0, count, 0.7, "random")
        rotations = Rotation.from_matrix(keys.linear)
        minimize_distortion(keys, rigid=True)  # compiled kernels loaded, caches warm
        ours, theirs = [], []
        for _ in range(repeats):
            start = time.perf_counter()
            result = minimize_distortion(keys, rigid=True)
            ours.append(time.perf_counter() - start)
            start = time.perf_counter()
            RotationSpline(keys.times, rotations)
            theirs.append(time.perf_counter() - start)
        records.append(
            {
                "M": count,
                "ours ms": statistics.median(ours) * 1e3,
                "RotationSpline ms": statistics.median(theirs) * 1e3,
                "ours / RotationSpline": statistics.median(ours) / statistics.median(theirs),
                "Newton its": sum(s.iterations for s in result.stages),
            }
        )
    return records


def targets(records: list[dict], timings: list[dict]) -> tuple[str, list[dict]]:
    ratios = np.array([r["ratio"] for r in records])
    optimal = np.array([r["ours / optimum"] for r in records])
    lowest = min(min(r["ours / optimum"], r["RotationSpline / optimum"]) for r in records)
    paper = [r["ms"] for r in records if r["M"] == 6]
    rows = [
        ("ours / true optimum, every set", float(optimal.max()), "<= 1.002", optimal.max() <= 1.002),
        ("ours / RotationSpline, every set", float(ratios.max()), "<= 1", ratios.max() <= 1.0),
        ("nothing below the optimum (shooting check)", lowest, ">= 1 - 1e-8", lowest >= 1 - 1e-8),
        (
            "max |AᵀA − I| before rigidification",
            max(r["deviation"] for r in records),
            "<= 1e-3",
            max(r["deviation"] for r in records) <= 1e-3,
        ),
        (
            "keyframes met (polynomial and rigid)",
            max(max(r["keyframe error (polynomial)"], r["keyframe error (rigid)"]) for r in records),
            "<= 1e-12",
            max(max(r["keyframe error (polynomial)"], r["keyframe error (rigid)"]) for r in records) <= 1e-12,
        ),
        ("paper size (M = 6): slowest ms", float(np.max(paper)), "< 100", np.max(paper) < 100),
        (
            "measurement cross-check (rel.)",
            max(r["check"] for r in records),
            "<= 1e-6",
            max(r["check"] for r in records) <= 1e-6,
        ),
    ]
    for row in timings:
        if row["M"] >= 100:
            q = row["ours / RotationSpline"]
            rows.append((f"time ours / RotationSpline, M = {row['M']}", q, "<= 20", q <= 20))
    records_out = [
        {"target": name, "measured": float(measured), "goal": goal, "status": "met" if met else "MISSED"}
        for name, measured, goal, met in rows
    ]
    return table("Targets", ["target", "measured", "goal", "status"], records_out), records_out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few sets only (seconds, for CI)")
    parser.add_argument(
        "--json", default=str(Path(__file__).with_name("results_rigid.json")), help="where to write the tables"
    )
    args = parser.parse_args(argv)
    quick = args.quick
    header = (
        f"affmotion {affmotion.__version__} rigid-mode benchmark, {date.today()}, Python {platform.python_version()}, "
        f"NumPy {np.__version__}, SciPy {scipy.__version__}, {platform.machine()}, {os.cpu_count()} CPUs, "
        "BLAS pinned to 1 thread" + (", --quick" if quick else "")
    )
    print(header)
    grid = (
        [(6, 0.7, s) for s in SPACINGS] + [(10, 1.05, "random")]
        if quick
        else [(m, step, s) for m in COUNTS for step in STEPS for s in SPACINGS]
    )
    seeds = 1 if quick else SEEDS
    repeats = 1 if quick else 3
    records = []
    with threadpool_limits(limits=1, user_api="blas"):
        for count, step, spacing in grid:
            for seed in range(seeds):
                records.append(one_set(seed, count, step, spacing, repeats))
    columns = ["M", "step", "spacing", "seed", "ours", "RotationSpline", "ratio", "ours / optimum"]
    columns += ["RotationSpline / optimum", "deviation", "ms", "Newton its"]
    print("\n" + table("1. Every set: ∫|ω̇|² of the rigid motions", columns + ["final weight", "check"], records))
    groups = []
    for key in ("M", "step", "spacing"):
        for value in sorted({r[key] for r in records}, key=str):
            groups.append(summary([r for r in records if r[key] == value], key) | {"group": f"{key} = {value}"})
    groups.append(summary(records, "all") | {"group": "all"})
    print(
        "\n"
        + table(
            "2. Distribution of ours / RotationSpline",
            ["group", "sets", "ratio <= 1", "median", "p10", "p90", "max", "max deviation", "median ms"],
            groups,
        )
    )
    with threadpool_limits(limits=1, user_api="blas"):
        timings = timing((20, 100) if quick else (6, 100, 500), repeats)
    print("\n" + table("3. Time beside RotationSpline (random spacing, step 0.7)", list(timings[0]), timings))
    text, target_records = targets(records, timings)
    print("\n" + text)
    results = {"header": header, "quick": quick, "sets": records, "distribution": groups, "timing": timings}
    results["targets"] = target_records
    Path(args.json).write_text(json.dumps(results, indent=1, allow_nan=False, default=str) + "\n")
    print(f"\nwritten to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
