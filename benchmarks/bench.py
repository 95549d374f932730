"""Benchmarks of affmotion: paper-size cases, scaling, peers, the banded-solve floor, evaluation.

Run ``make bench`` (or ``python benchmarks/bench.py``); ``--quick`` runs small
sizes only (CI uses it to keep the script working). Prints tables and writes
them as JSON (``--json PATH``, default benchmarks/results.json).

Every time is the median of several runs in this process. BLAS is pinned to
one thread around the solves by the library itself.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
import tracemalloc
from datetime import date
from pathlib import Path

import numpy as np
import scipy
import scipy.linalg as la
import scipy.optimize as so
from scipy.spatial.transform import Rotation
from threadpoolctl import threadpool_limits

import affmotion
from affmotion import Keyframes, ReducedProblem, Rigidity, examples, interpolate, minimize_distortion, optimize


def median_time(function, repeats: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeats):
        started = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - started)
    return statistics.median(times), result


def smooth_keyframes(count: int, seed: int = 0) -> Keyframes:
    """Random smooth 3D keyframes: rotation, stretch and translation from a few sinusoids, ~8 keyframes a wave."""
    rng = np.random.default_rng(seed)
    t = np.arange(count) / 8.0

    def wave(dim, amplitude):
        a = rng.normal(scale=amplitude, size=(4, dim))
        w = rng.uniform(0.5, 1.5, size=(4, 1))
        phase = rng.uniform(0, 2 * np.pi, size=(4, dim))
        return np.sum(a[None] * np.sin(w[None] * t[:, None, None] * np.pi / 2 + phase[None]), axis=1)

    rotations = Rotation.from_rotvec(wave(3, 1.0)).as_matrix()
    stretch = np.exp(wave(3, 0.15))
    return Keyframes(linear=rotations * stretch[:, None, :], translation=wave(3, 2.0))


def table(title: str, header: list[str], rows: list[list[object]]) -> str:
    cells = [[str(c) for c in header]] + [[c if isinstance(c, str) else f"{c:.4g}" for c in row] for row in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(header))]
    lines = [title, "  ".join(h.rjust(w) for h, w in zip(cells[0], widths))]
    lines += ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells[1:]]
    return "\n".join(lines)


# --- 1. paper-size cases ------------------------------------------------------------------


def paper_cases(repeats: int):
    rows = []
    for name in examples.names():
        ex = examples.get(name)
        seconds, result = median_time(lambda: minimize_distortion(ex.keyframes, ex.objective, **ex.options), repeats)
        newton = [s.seconds for s in result.stages if s.iterations]
        rows.append(
            [
                name,
                len(ex.keyframes),
                ex.keyframes.dim,
                seconds * 1e3,
                max(newton) * 1e3 if newton else 0.0,
                sum(s.iterations for s in result.stages),
            ]
        )
    return table(
        "1. Paper-size cases (whole minimize_distortion pipeline)",
        ["example", "M", "d", "total ms", "slowest Newton solve ms", "Newton its"],
        rows,
    ), rows


# --- 2. scaling ---------------------------------------------------------------------------


def scaling(sizes: list[int], repeats: int):
    rows, totals = [], {}
    for count in sizes:
        keys = smooth_keyframes(count)
        runs = 1 if count >= 5000 else repeats
        tracemalloc.start()
        seconds, result = median_time(lambda: minimize_distortion(keys, knots_per_interval=1), runs)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        stage = result.stages[-1]
        totals[count] = seconds
        rows.append(
            [
                count,
                seconds,
                stage.iterations,
                stage.seconds / max(stage.iterations, 1) * 1e3,
                peak / 2**20,
                result.ratio,
                "yes" if result.converged else "NO",
            ]
        )
    for row in rows:
        bigger = row[0] * 10
        row.append(totals[bigger] / totals[row[0]] if bigger in totals else "")
    return table(
        "2. Scaling: smooth 3D keyframes, R*, one knot per interval (time under tracemalloc)",
        ["M", "total s", "Newton its", "ms / it", "peak MiB", "value / bound", "converged", "time(10M)/time(M)"],
        rows,
    ), rows


# --- 3. peers -----------------------------------------------------------------------------


def reduced_problem(keys: Keyframes, objective) -> tuple[affmotion.AffineSplineMotion, ReducedProblem]:
    """Our start (one knot per interval) and the reduced problem on it, which scipy.optimize gets too."""
    start = interpolate(keys).insert_knots(np.arange(len(keys) - 1) + 0.5)
    return start, ReducedProblem(start, keys, objective)


def peers(sizes: list[int], repeats: int, budget: float):
    rows = []
    objective = Rigidity(order=2)
    for count in sizes:
        keys = smooth_keyframes(count, seed=1).with_times("uniform")
        start, problem = reduced_problem(keys, objective)
        ours_time, ours = median_time(lambda: optimize(start, keys, objective), repeats)
        target = ours.value * (1 + 1e-8)
        row = [count, ours_time * 1e3, ours.iterations]
        for method in ("L-BFGS-B", "trust-constr"):
            reached = {"time": None}
            started = time.perf_counter()

            def watch(x, *args):
                if reached["time"] is None and problem.value(x) <= target:
                    reached["time"] = time.perf_counter() - started
                    raise StopIteration
                if time.perf_counter() - started > budget:
                    raise StopIteration

            kwargs = dict(jac=problem.gradient, callback=watch)
            if method == "trust-constr":
                kwargs["hess"] = problem.hessian
                kwargs["options"] = {"gtol": 1e-14, "xtol": 1e-16, "maxiter": 100000}
            else:
                kwargs["options"] = {"ftol": 1e-16, "gtol": 1e-14, "maxiter": 100000, "maxcor": 20}
            with threadpool_limits(limits=1, user_api="blas"):
                try:
                    result = so.minimize(problem.value, problem.x0, method=method, **kwargs)
                    final = result.fun
                except StopIteration:
                    final = None
            if reached["time"] is None:
                best = final if final is not None else float("nan")
                row += [f"> {budget:.0f} s" if final is None else f"stalled at {best / ours.value - 1:.1e} above", ""]
            else:
                row += [reached["time"] * 1e3, reached["time"] / ours_time]
        rows.append(row)
    return table(
        "3. Peers: same problem and knots, time to reach our value (relative 1e-8)",
        ["M", "ours ms", "our its", "L-BFGS-B ms", "ratio", "trust-constr ms", "ratio"],
        rows,
    ), rows


# --- 4. the floor -------------------------------------------------------------------------


def floor(sizes: list[int], repeats: int):
    rows = []
    objective = Rigidity(order=2)
    for count in sizes:
        keys = smooth_keyframes(count, seed=2).with_times("uniform")
        start, _ = reduced_problem(keys, objective)
        # One Newton iteration = assembly + reduction + factor + solve + line search: time three, divide.
        per_iteration, _ = median_time(lambda: optimize(start, keys, objective, max_iter=3, tol=0.0), repeats)
        # The Hessian after three steps, where it is positive definite, as in the iterations that count.
        near = ReducedProblem(optimize(start, keys, objective, max_iter=3).motion, keys, objective)
        banded = near.banded_hessian(near.x0)
        u = banded.shape[0] - 1
        rhs = np.ones(banded.shape[1])

        def solve():
            with threadpool_limits(limits=1, user_api="blas"):
                factor = la.cholesky_banded(banded, lower=True)
                return la.cho_solve_banded((factor, True), rhs)

        solve_time, _ = median_time(solve, max(repeats, 5))
        per_iteration /= 3
        rows.append([count, banded.shape[1], u, per_iteration * 1e3, solve_time * 1e3, per_iteration / solve_time])
    return table(
        "4. Floor: one Newton iteration vs one banded Cholesky factor + solve of its size",
        ["M", "unknowns", "half band", "Newton it ms", "cholesky+solve ms", "ratio"],
        rows,
    ), rows


# --- 5. evaluation ------------------------------------------------------------------------


def evaluation(samples: int, repeats: int):
    from affmotion import baselines

    keys = smooth_keyframes(50, seed=3)
    motions = {"optimised spline": minimize_distortion(keys).motion}
    for name in ("polar", "matrix_log"):
        try:
            motions[name] = getattr(baselines, name)(keys)
        except ValueError as error:
            motions[name] = str(error)
    t = np.linspace(0.0, len(keys) - 1.0, samples)
    rows = []
    ours = None
    for name, motion in motions.items():
        if isinstance(motion, str):
            rows.append([name, "fails: " + (motion if len(motion) < 50 else motion[:47] + "..."), "", ""])
            continue
        # In chunks of 100 000: one call for all 10^6 would time the page faults
        # of a fresh 128 MB result more than the evaluation.
        chunks = np.array_split(t, max(1, samples // 100_000))
        motion(chunks[0])
        seconds, _ = median_time(lambda: [motion(chunk) for chunk in chunks], max(repeats, 5))
        fps = samples / seconds
        ours = ours or fps
        rows.append([name, fps, seconds * 1e6 / samples, ours / fps])
    return table(
        f"5. Evaluation: frames per second of motion(t), {samples:,} parameters in chunks of 100 000, 50 keyframes",
        ["method", "frames / s", "µs / frame", "ours / this"],
        rows,
    ), rows


def targets(results: dict) -> str:
    """The issue's targets, each with its measured value and whether it is met."""
    rows = []

    def add(name, value, goal, met):
        rows.append([name, value if isinstance(value, str) else f"{value:.3g}", goal, "met" if met else "MISSED"])

    scaling = {row[0]: row for row in results["scaling"]}
    if 1000 in scaling and 10000 in scaling:
        ratio = scaling[10000][1] / scaling[1000][1]
        add("time(10 000) / time(1 000)", ratio, "<= 12", ratio <= 12)
        add("M = 10 000 total s", scaling[10000][1], "< 30", scaling[10000][1] < 30)
        add("M = 10 000 peak MiB", scaling[10000][4], "< 2048", scaling[10000][4] < 2048)
    for row in results["peers"]:
        ratios = [r for r in (row[4], row[6]) if not isinstance(r, str)]
        if row[0] in (100, 1000) and ratios:
            goal = 10 if row[0] == 100 else 100
            add(f"faster SciPy optimiser / ours, M = {row[0]}", min(ratios), f">= {goal}", min(ratios) >= goal)
    for row in results["floor"]:
        add(f"Newton iteration / banded Cholesky, M = {row[0]}", row[5], "<= 10", row[5] <= 10)
    slowest = max(row[4] for row in results["paper"])
    add("slowest Newton solve, paper cases (ms)", slowest, "< 50", slowest < 50)
    for row in results["evaluation"]:
        if row[0] == "polar" and not isinstance(row[3], str):
            add("frames/s ours / polar", row[3], ">= 10", row[3] >= 10)
    return table("Targets (issue 7)", ["target", "measured", "goal", ""], rows)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes only (seconds, for CI)")
    parser.add_argument(
        "--json", default=str(Path(__file__).with_name("results.json")), help="where to write the tables"
    )
    args = parser.parse_args(argv)
    quick = args.quick
    repeats = 1 if quick else 3
    sections = [
        ("paper", lambda: paper_cases(repeats)),
        ("scaling", lambda: scaling([10, 100] if quick else [10, 100, 1000, 10000], repeats)),
        ("peers", lambda: peers([4] if quick else [4, 100, 1000], repeats, 20.0 if quick else 180.0)),
        ("floor", lambda: floor([10] if quick else [100, 1000, 10000], repeats)),
        ("evaluation", lambda: evaluation(10_000 if quick else 1_000_000, repeats)),
    ]
    header = (
        f"affmotion {affmotion.__version__} benchmarks, {date.today()}, Python {platform.python_version()}, "
        f"NumPy {np.__version__}, SciPy {scipy.__version__}, {platform.machine()}"
    )
    print(header)
    results = {"header": header, "quick": quick}
    for name, run in sections:
        text, rows = run()
        print("\n" + text, flush=True)
        results[name] = rows
    if not quick:
        print("\n" + targets(results))
    Path(args.json).write_text(json.dumps(results, indent=1, default=str) + "\n")
    print(f"\nwritten to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
