"""Benchmarks of affmotion: paper-size cases, scaling, peers, the banded-solve floor, evaluation, targets.

Run ``make bench`` (or ``python benchmarks/bench.py``); ``--quick`` runs small
sizes only (CI uses it to keep the script working). Prints tables and writes
them as JSON (``--json PATH``, default benchmarks/results.json): one list of
records (dicts, keyed like the table columns) per table, and ``targets``.

BLAS is pinned to one thread (threadpoolctl) around everything, in this
process and in the child processes of table 2. Every time is the median of
three runs (one with ``--quick``; the floor's at least three and five), fewer
when runs are slow: repeats stop once a case has used about 20 s, so the
``M = 10 000`` cases are timed once. The machine may be shared: expect noise.

Keyframes come from two generators (``GENERATORS``): ``smooth`` (a few
sinusoids, about eight keyframes a wave) and ``random-walk`` (rotation vectors
and translations are cumulative sums of Gaussian steps, stretches uniform in
[0.9, 1.1] per axis): rough data, where the Newton iteration needs more steps.

1. Paper-size cases: the whole ``minimize_distortion`` pipeline on the built-in
   examples (FIG. 1-7); its total time, its slowest Newton stage, its steps.
2. Scaling: ``minimize_distortion(keys, knots_per_interval=k)`` for both
   generators and k = 1, 3 (R*, uniform refinement), and the default call
   ``minimize_distortion(keys)`` (k = "default": refinement by the certificate). Each case runs in a fresh
   child process (``--case``), so that its peak memory can be measured without
   slowing it down: ``peak MiB`` is the growth of the child's maximum resident
   set size (``resource.getrusage(...).ru_maxrss``) from just before the first
   run (after imports and making the keyframes) to after the last; tracemalloc
   would slow large cases several-fold. ``its / stage`` lists the Newton steps
   of each refinement stage, ``ms / it`` is their seconds over their steps,
   ``time(10M)/time(M)`` compares with the row ten times larger.
3. Peers: SciPy's ``minimize`` on exactly our reduced problem (same knots, one
   per interval, same start ``x0``): L-BFGS-B, Newton-CG and trust-krylov
   (with ``hessp=problem.hessian_vector``), trust-constr (with the exact sparse
   ``hess=problem.hessian``), all given value and gradient by one call
   (``jac=True`` with ``problem.value_and_gradient``). The time is to reach our
   value to relative 1e-8. Nothing extra is evaluated inside the timed region:
   the callback takes SciPy's new-style ``intermediate_result``, whose ``fun``
   is the value SciPy already computed at the iterate, compares it with the
   target and raises ``StopIteration`` (also when the time budget is spent);
   the time is read in that callback. Afterwards, outside the timing, the
   value at the returned ``x`` is recomputed with ``problem.value`` and must
   be within the target (else the cell says how far above it stopped). Our
   time is ``optimize`` from the motion, so it includes building the reduced
   problem, which the peers get for free. ``speed-up`` is the fastest peer's
   time over ours.
4. Floor: one Newton iteration of ``optimize`` against one
   ``scipy.linalg.cholesky_banded`` + ``cho_solve_banded`` of the reduced
   Hessian (its own size and band). The iteration (``Newton it ms``, on which
   the ratio stands) is the average over the whole run,
   (t(run) - t(max_iter=1)) / (its(run) - 1), which removes the set-up and
   the final check and counts every kind of step the run takes; beside it,
   ``Gauss-Newton it ms`` is that of the second and third steps (Gauss–Newton,
   the cheapest): (t(max_iter=3) - t(max_iter=1)) / 2. The Hessian is the one at the start; if it is not
   positive definite its diagonal is shifted (Gershgorin) - the work of a
   banded Cholesky does not depend on the values.
5. Evaluation: frames per second of ``motion(t)`` for our optimised spline and
   the baselines.
6. Cold start: wall seconds of fresh processes, imports included: ``affmotion
   --help``, the fig5 pipeline (neither may load numba), and a random walk
   large enough for the compiled kernels, with an empty numba cache (the
   one-off compilation), then with that cache warm, and with the kernels off
   (``AFFMOTION_KERNELS=numpy``).
7. Defaults: the default call ``minimize_distortion(keys)`` (refinement by
   the certificate to ``DEFAULT_TARGET_RATIO``) on the paper's examples
   (their own options, ``knots_per_interval`` left out) and on ``large_rotations``
   keyframes (``SETS`` seeds in 2D and 3D; 4 with ``--quick``), against
   polar, matrix-log and componentwise interpolation (R* of each by
   :func:`affmotion.analysis.measures.rigidity`), and its time over the
   one-knot call's.

Targets: the issue's goals ("The optimiser on rough and large data"), each
with its measured number and met / MISSED, or "n/a (quick)" / "not run" when
its size was not run.
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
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
from affmotion.analysis import baselines, measures

CASE_BUDGET = 20.0  # seconds a case may spend on repeats beyond its first run


def median_time(function, repeats: int, budget: float = CASE_BUDGET) -> tuple[float, object]:
    """Median seconds of ``function()`` over ``repeats`` runs (fewer once ``budget`` s are spent), and its result."""
    times, result = [], None
    while len(times) < repeats and (not times or sum(times) < budget):
        started = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - started)
    return statistics.median(times), result


# --- keyframe generators ------------------------------------------------------------------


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


def random_walk(count: int, seed: int = 0) -> Keyframes:
    """Rough 3D keyframes at times 0..M-1: a random walk of rotation vectors (steps N(0, 0.25²)) and
    translations (steps N(0, 1)), each column stretched by a factor uniform in [0.9, 1.1]."""
    rng = np.random.default_rng(seed)
    rotations = Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.25, size=(count, 3)), axis=0)).as_matrix()
    stretch = rng.uniform(0.9, 1.1, size=(count, 3))
    translation = np.cumsum(rng.normal(size=(count, 3)), axis=0)
    return Keyframes(
        linear=rotations * stretch[:, None, :], translation=translation, times=np.arange(count, dtype=float)
    )


GENERATORS = {"smooth": smooth_keyframes, "random-walk": random_walk}


def large_rotations(seed: int, dim: int) -> Keyframes:
    """4–8 keyframes: rotation steps of 0.2–1.5 rad (random axes in 3D, random sense in 2D), stretches
    exp(±0.3) per axis, shears 0.1·N(0, 1): where a fixed knot count loses to polar interpolation
    (tests/test_defaults.py uses them too)."""
    rng = np.random.default_rng([seed, dim])
    count = int(rng.integers(4, 9))
    sizes = rng.uniform(0.2, 1.5, count)
    if dim == 3:
        axes = rng.normal(size=(count, 3))
        steps = Rotation.from_rotvec(axes / np.linalg.norm(axes, axis=1, keepdims=True) * sizes[:, None])
        rotations = np.stack([np.linalg.multi_dot([np.eye(3), *steps[: i + 1].as_matrix()]) for i in range(count)])
    else:
        a = np.cumsum(rng.choice([-1.0, 1.0], count) * sizes)
        rotations = np.stack([np.stack([np.cos(a), -np.sin(a)], -1), np.stack([np.sin(a), np.cos(a)], -1)], -2)
    shear = np.eye(dim) + np.triu(rng.normal(scale=0.1, size=(count, dim, dim)), 1)
    stretch = np.exp(rng.uniform(-0.3, 0.3, size=(count, 1, dim)))
    return Keyframes(linear=rotations @ (shear * stretch), translation=np.cumsum(rng.normal(size=(count, dim)), 0))


# --- tables -------------------------------------------------------------------------------


def cell(value: object) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "yes" if value else "NO"
    if isinstance(value, str):
        return value
    if isinstance(value, (list, tuple)):
        return " ".join(cell(v) for v in value)
    if isinstance(value, (int, np.integer)):
        return str(value)
    return f"{value:.4g}"


def table(title: str, columns: list[tuple[str, object]], records: list[dict]) -> str:
    """A text table: ``columns`` are (header, key or function of the record)."""
    cells = [[header for header, _ in columns]]
    for record in records:
        cells.append([cell(get(record) if callable(get) else record.get(get)) for _, get in columns])
    widths = [max(len(r[i]) for r in cells) for i in range(len(columns))]
    lines = [title] + ["  ".join(c.rjust(w) for c, w in zip(r, widths)) for r in cells]
    return "\n".join(lines)


# --- 1. paper-size cases ------------------------------------------------------------------


def paper_cases(repeats: int):
    records = []
    for name in examples.names():
        ex = examples.get(name)
        seconds, result = median_time(lambda: minimize_distortion(ex.keyframes, ex.objective, **ex.options), repeats)
        newton = [s.seconds for s in result.stages if s.iterations]
        records.append(
            {
                "example": name,
                "M": len(ex.keyframes),
                "d": ex.keyframes.dim,
                "total ms": seconds * 1e3,
                "slowest Newton solve ms": max(newton) * 1e3 if newton else 0.0,
                "Newton its": sum(s.iterations for s in result.stages),
            }
        )
    columns = [(key, key) for key in records[0]]
    return table("1. Paper-size cases (whole minimize_distortion pipeline)", columns, records), records


# --- 2. scaling ---------------------------------------------------------------------------


def max_rss_mib() -> float:
    """The process's peak resident set size so far, MiB (ru_maxrss is KiB on Linux, bytes on macOS)."""
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 2**20 if sys.platform == "darwin" else peak / 2**10


def scaling_case(generator: str, count: int, knots_per_interval: int | str, repeats: int) -> dict:
    """One row of table 2, measured in this (fresh) process; see the module docstring."""
    keys = GENERATORS[generator](count)
    options = {} if knots_per_interval == "default" else {"knots_per_interval": knots_per_interval}
    gc.collect()
    before = max_rss_mib()
    with threadpool_limits(limits=1, user_api="blas"):
        seconds, result = median_time(lambda: minimize_distortion(keys, **options), repeats)
    newton = [s for s in result.stages if s.action != "interpolate"]
    iterations = sum(s.iterations for s in newton)
    return {
        "generator": generator,
        "knots / interval": knots_per_interval,
        "M": count,
        "total s": seconds,
        "its / stage": [s.iterations for s in newton],
        "ms / it": sum(s.seconds for s in newton) / max(iterations, 1) * 1e3,
        "peak MiB": max_rss_mib() - before,
        "value / bound": result.ratio,
        "converged": bool(result.converged),
    }


def run_case(generator: str, count: int, knots_per_interval: int, repeats: int) -> dict:
    """``scaling_case`` in a child process (this script with ``--case``), for an honest peak memory."""
    command = [sys.executable, __file__, "--case", generator, str(count), str(knots_per_interval), str(repeats)]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command[1:])} failed:\n{done.stderr}")
    return json.loads(done.stdout.splitlines()[-1])


def scaling(plan: dict[tuple[str, int], list[int]], repeats: int):
    """Table 2: ``plan`` maps (generator, knots per interval) to the sizes M to run."""
    records = []
    for (generator, knots), sizes in plan.items():
        rows = [run_case(generator, count, knots, repeats) for count in sizes]
        totals = {row["M"]: row["total s"] for row in rows}
        for row in rows:
            bigger = totals.get(row["M"] * 10)
            row["time(10M)/time(M)"] = bigger / row["total s"] if bigger is not None else None
        records += rows
    columns = [(key, key) for key in records[0]]
    title = "2. Scaling: 3D keyframes, R*, uniform knots (each case in its own process; peak = max RSS growth)"
    return table(title, columns, records), records


# --- 3. peers -----------------------------------------------------------------------------

PEER_OPTIONS = {
    "L-BFGS-B": {"ftol": 1e-16, "gtol": 1e-14, "maxiter": 10**6, "maxcor": 20},
    "trust-krylov": {"gtol": 1e-14, "maxiter": 10**6},
    "Newton-CG": {"xtol": 1e-16, "maxiter": 10**6},
    "trust-constr": {"gtol": 1e-14, "xtol": 1e-16, "maxiter": 10**6},
}


def reduced_problem(keys: Keyframes, objective) -> tuple[affmotion.AffineSplineMotion, ReducedProblem]:
    """Our start (one knot per interval) and the reduced problem on it, which scipy.optimize gets too."""
    start = interpolate(keys).insert_knots(keys.resolved().times[:-1] + 0.5 * np.diff(keys.resolved().times))
    return start, ReducedProblem(start, keys, objective)


def peer_run(problem: ReducedProblem, method: str, target: float, budget: float) -> dict:
    """One SciPy run: seconds to reach ``target`` (None if not), iterations, value where it stopped, out of time."""
    state = {"seconds": None, "iterations": 0, "out of time": False}
    extra = {"hessp": problem.hessian_vector} if method in ("trust-krylov", "Newton-CG") else {}
    if method == "trust-constr":
        extra = {"hess": problem.hessian}

    def watch(intermediate_result):  # new-style callback: its `fun` costs no evaluation
        state["iterations"] += 1
        elapsed = time.perf_counter() - started
        if intermediate_result.fun <= target:
            state["seconds"] = elapsed
            raise StopIteration
        if elapsed > budget:
            state["out of time"] = True
            raise StopIteration

    started = time.perf_counter()
    result = so.minimize(
        problem.value_and_gradient,
        problem.x0,
        jac=True,
        method=method,
        callback=watch,
        options=PEER_OPTIONS[method],
        **extra,
    )
    elapsed = time.perf_counter() - started
    state["value"] = problem.value(result.x)  # outside the timing: check SciPy's word
    if state["value"] > target:
        state["seconds"] = None
    elif state["seconds"] is None:  # it got there at its own stop
        state["seconds"] = elapsed
    return state


def peer(problem: ReducedProblem, method: str, value: float, budget: float, repeats: int) -> dict:
    """Median time of ``method`` to reach ``value`` to relative 1e-8, repeated while cheap."""
    target = value + 1e-8 * abs(value)
    times = []
    while len(times) < repeats and sum(times) < CASE_BUDGET:
        run = peer_run(problem, method, target, budget)
        if run["seconds"] is None:
            break
        times.append(run["seconds"])
    return {
        "ms": statistics.median(times) * 1e3 if run["seconds"] is not None else None,
        "iterations": run["iterations"],
        "above": run["value"] / value - 1,
        "out of time": run["out of time"],
    }


def peer_cell(result: dict) -> str:
    if result["ms"] is not None:
        return f"{result['ms']:.4g} ({result['iterations']})"
    if result["out of time"]:
        return f"out of time ({result['iterations']})"
    return f"stopped {result['above']:.1e} above"


def peers(sizes: list[int], repeats: int, budget: float):
    records = []
    objective = Rigidity(order=2)
    for generator, make in GENERATORS.items():
        for count in sizes:
            keys = make(count, seed=1).with_times("uniform")
            start, problem = reduced_problem(keys, objective)
            ours_time, ours = median_time(lambda: optimize(start, keys, objective), repeats)
            value = objective.value(ours.motion)
            record = {"generator": generator, "M": count, "unknowns": problem.size, "ours ms": ours_time * 1e3}
            record |= {"our its": ours.iterations, "converged": bool(ours.converged), "budget s": budget}
            record["peers"] = {method: peer(problem, method, value, budget, repeats) for method in PEER_OPTIONS}
            reached = {m: r["ms"] for m, r in record["peers"].items() if r["ms"] is not None}
            record["fastest peer"] = min(reached, key=reached.get) if reached else None
            record["speed-up"] = reached[record["fastest peer"]] / record["ours ms"] if reached else None
            records.append(record)
    columns = [(key, key) for key in ("generator", "M", "unknowns", "ours ms", "our its", "converged")]
    columns += [(f"{m} ms (its)", lambda r, m=m: peer_cell(r["peers"][m])) for m in PEER_OPTIONS]
    columns += [("fastest peer", "fastest peer"), ("speed-up", "speed-up")]
    title = "3. Peers: SciPy on the same reduced problem (jac=True), time to reach our value to relative 1e-8"
    return table(title, columns, records), records


# --- 4. the floor -------------------------------------------------------------------------


def newton_iteration_seconds(start, keys: Keyframes, objective, repeats: int) -> tuple[float, float]:
    """Seconds of one Newton iteration, without the set-up: (Gauss–Newton, average over the whole run).

    The first is the difference of 3 and 1 iterations per iteration: the
    second and third steps, Gauss–Newton ones (no second-order part, no
    shift). The second is the difference of the whole run and 1 iteration
    per iteration: the steps the run takes, exact Newton ones with their
    retries, regional and negative-curvature steps included.
    """
    # Once untimed: what is worked out once per knot vector (quadrature basis, reduction layout) is set-up.
    optimize(start, keys, objective, max_iter=1, tol=0.0)
    runs = {}
    for max_iter, tol in ((1, 0.0), (3, 0.0), (50, 1e-10)):
        runs[max_iter] = median_time(lambda: optimize(start, keys, objective, max_iter=max_iter, tol=tol), repeats)

    def per_step(last: int) -> float:
        steps = runs[last][1].iterations - runs[1][1].iterations
        if steps <= 0:  # converged in one step: time the whole run of that step
            return runs[1][0] / max(runs[1][1].iterations, 1)
        return (runs[last][0] - runs[1][0]) / steps

    return per_step(3), per_step(50)


def positive_definite_band(banded: np.ndarray) -> tuple[np.ndarray, bool]:
    """``banded`` (lower storage) itself if its Cholesky exists, else with its diagonal shifted (Gershgorin)."""
    try:
        la.cholesky_banded(banded, lower=True)
        return banded, False
    except la.LinAlgError:
        size = banded.shape[1]
        absolute = np.abs(banded)
        rows = absolute.sum(axis=0)  # column sums of the lower part ...
        for k in range(1, banded.shape[0]):
            rows[k:] += absolute[k, : size - k]  # ... plus row sums of the strict lower part
        shifted = banded.copy()
        shifted[0] = rows + 1.0
        return shifted, True


def floor(sizes: list[int], repeats: int):
    records = []
    objective = Rigidity(order=2)
    for generator, make in GENERATORS.items():
        for count in sizes:
            keys = make(count, seed=2).with_times("uniform")
            start, problem = reduced_problem(keys, objective)
            gauss_newton, iteration = newton_iteration_seconds(start, keys, objective, max(repeats, 3))
            banded, shifted = positive_definite_band(problem.banded_hessian(problem.x0))
            rhs = np.ones(banded.shape[1])

            def solve(banded=banded, rhs=rhs):
                factor = la.cholesky_banded(banded, lower=True)
                return la.cho_solve_banded((factor, True), rhs)

            solve_time, _ = median_time(solve, max(repeats, 5))
            records.append(
                {
                    "generator": generator,
                    "M": count,
                    "unknowns": banded.shape[1],
                    "half band": banded.shape[0] - 1,
                    "Gauss-Newton it ms": gauss_newton * 1e3,
                    "Newton it ms": iteration * 1e3,
                    "cholesky+solve ms": solve_time * 1e3,
                    "ratio": iteration / solve_time,
                    "shifted": shifted,
                }
            )
    columns = [(key, key) for key in records[0] if key != "shifted"]
    title = "4. Floor: one Newton iteration vs one cholesky_banded + cho_solve_banded of its size"
    return table(title, columns, records), records


# --- 5. evaluation ------------------------------------------------------------------------


def evaluation(samples: int, repeats: int):
    from affmotion.analysis import baselines

    keys = smooth_keyframes(50, seed=3)
    motions = {"optimised spline": minimize_distortion(keys).motion}
    for name in ("polar", "matrix_log"):
        try:
            motions[name] = getattr(baselines, name)(keys)
        except ValueError as error:
            motions[name] = str(error)
    t = np.linspace(0.0, len(keys) - 1.0, samples)
    records, ours = [], None
    for name, motion in motions.items():
        if isinstance(motion, str):
            failure = "fails: " + (motion if len(motion) < 50 else motion[:47] + "...")
            records.append({"method": name, "frames / s": failure, "µs / frame": None, "ours / this": None})
            continue
        # In chunks of 100 000: one call for all 10^6 would time the page faults
        # of a fresh 128 MB result more than the evaluation.
        chunks = np.array_split(t, max(1, samples // 100_000))
        motion(chunks[0])
        seconds, _ = median_time(lambda: [motion(chunk) for chunk in chunks], max(repeats, 5))
        fps = samples / seconds
        ours = ours or fps
        records.append(
            {"method": name, "frames / s": fps, "µs / frame": seconds * 1e6 / samples, "ours / this": ours / fps}
        )
    title = f"5. Evaluation: frames per second of motion(t), {samples:,} parameters in chunks of 100 000, 50 keyframes"
    return table(title, [(key, key) for key in records[0]], records), records


# --- 6. cold start -----------------------------------------------------------------------

_COLD = {
    "affmotion --help": "from affmotion.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass",
    "fig5 pipeline": "from affmotion import examples, minimize_distortion\nminimize_distortion(examples.get('fig5').keyframes)",
}


def _random_walk_run(count: int) -> str:
    return (
        f"import sys; sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
        "from bench import random_walk\nfrom affmotion import minimize_distortion\n"
        f"minimize_distortion(random_walk({count}), knots_per_interval=1)"
    )


def cold_start(count: int) -> tuple[str, list[dict]]:
    """Wall seconds of fresh processes: imports, and numba's compilation (empty cache) or loading (warm cache)."""
    import tempfile

    def run(code: str, **env) -> tuple[float, bool]:
        script = code + "\nimport sys\nprint('numba' in sys.modules)"
        start = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-c", script], capture_output=True, text=True, check=True, env=os.environ | env
        )
        return time.perf_counter() - start, done.stdout.strip().endswith("True")

    records = []
    with tempfile.TemporaryDirectory() as cache:
        cases = [
            *((name, code, {}) for name, code in _COLD.items()),
            (f"random walk M = {count}, empty numba cache", _random_walk_run(count), {"NUMBA_CACHE_DIR": cache}),
            (f"random walk M = {count}, warm numba cache", _random_walk_run(count), {"NUMBA_CACHE_DIR": cache}),
            (f"random walk M = {count}, NumPy only", _random_walk_run(count), {"AFFMOTION_KERNELS": "numpy"}),
        ]
        for name, code, env in cases:
            seconds, numba = run(code, **env)
            records.append({"process": name, "wall s": seconds, "numba loaded": numba})
    title = "6. Cold start: fresh processes (Python start and imports included)"
    return table(title, [(key, key) for key in records[0]], records), records


# --- 7. defaults ---------------------------------------------------------------------------

SETS = 40
BASELINES = {"polar": baselines.polar, "matrix log": baselines.matrix_log, "componentwise": baselines.componentwise}


def _baseline_rstar(method, keys: Keyframes) -> float | None:
    try:
        return measures.rigidity(method(keys), order=2)
    except affmotion.InputError:  # a keyframe without a real logarithm: matrix_log has no motion
        return None


def default_sets(count: int, repeats: int) -> list[dict]:
    records = []
    for dim in (2, 3):
        for seed in range(count):
            keys = large_rotations(seed, dim)
            seconds, result = median_time(lambda: minimize_distortion(keys), repeats)
            fixed_seconds, fixed = median_time(lambda: minimize_distortion(keys, knots_per_interval=1), repeats)
            record = {"d": dim, "seed": seed, "M": len(keys), "default ms": seconds * 1e3}
            record["1-knot ms"] = fixed_seconds * 1e3
            record["value / bound"] = result.ratio if np.isfinite(result.ratio) else None
            record["converged"] = bool(result.converged)
            for name, method in BASELINES.items():
                value = _baseline_rstar(method, keys)
                record[f"default / {name}"] = None if value is None else result.value / value
                record[f"1 knot / {name}"] = None if value is None else fixed.value / value
            records.append(record)
    return records


def defaults(count: int, repeats: int):
    paper = []
    for name in examples.names():
        ex = examples.get(name)
        options = {k: v for k, v in ex.options.items() if k != "knots_per_interval"}
        seconds, result = median_time(lambda: minimize_distortion(ex.keyframes, ex.objective, **options), repeats)
        ratio = result.ratio if np.isfinite(result.ratio) else None  # a bound of 0: no ratio
        paper.append({"example": name, "default ms": seconds * 1e3, "value / bound": ratio})
    sets = default_sets(count, repeats)
    summary = []
    for name in BASELINES:
        for who in ("default", "1 knot"):
            ratios = [r[f"{who} / {name}"] for r in sets if r[f"{who} / {name}"] is not None]
            summary.append(
                {
                    "baseline": name,
                    "ours": who,
                    "sets": len(ratios),
                    "ours below it": sum(q < 1 for q in ratios),
                    "worst ours / it": max(ratios),
                    "median ours / it": statistics.median(ratios),
                }
            )
    slower = [r["default ms"] / r["1-knot ms"] for r in sets]
    timing = {"median default / 1-knot time": statistics.median(slower), "max": max(slower)}
    timing["median default ms"] = statistics.median(r["default ms"] for r in sets)
    timing["not converged"] = sum(not r["converged"] for r in sets)
    text = "\n\n".join(
        [
            table("7a. Default call on the paper's examples", [(k, k) for k in paper[0]], paper),
            table(
                f"7b. Default call vs baselines: large_rotations, {count} sets each in 2D and 3D (R*)",
                [(k, k) for k in summary[0]],
                summary,
            ),
            table("7c. Default call: time over the one-knot call's", [(k, k) for k in timing], [timing]),
        ]
    )
    return text, {"paper": paper, "sets": sets, "summary": summary, "timing": timing}


# --- targets ------------------------------------------------------------------------------


def target(name: str, measured: float | None, goal: str, met: bool, quick: bool) -> dict:
    if measured is None:
        return {"target": name, "measured": None, "goal": goal, "status": "n/a (quick)" if quick else "not run"}
    return {"target": name, "measured": measured, "goal": goal, "status": "met" if met else "MISSED"}


def scaling_targets(results: dict, quick: bool) -> list[dict]:
    rows = {(r["generator"], r["knots / interval"], r["M"]): r for r in results["scaling"]}
    found = []
    for generator in GENERATORS:
        for knots in (1, 3):
            for count in (200, 2000, 10000):
                row = rows.get((generator, knots, count))
                most = max(row["its / stage"]) if row else None
                name = f"Newton its per stage, {generator}, {knots} knot(s)/interval, M = {count}"
                found.append(target(name, most, "<= 30", most is not None and most <= 30, quick))
            for small in (200, 1000):
                row = rows.get((generator, knots, small))
                ratio = row["time(10M)/time(M)"] if row else None
                name = f"time({10 * small}) / time({small}), {generator}, {knots} knot(s)/interval"
                found.append(target(name, ratio, "<= 12", ratio is not None and ratio <= 12, quick))
    big = rows.get(("random-walk", 1, 10000))
    seconds, peak = (big["total s"], big["peak MiB"]) if big else (None, None)
    found.append(target("M = 10 000 random-walk, total s", seconds, "< 30", big is not None and seconds < 30, quick))
    found.append(target("M = 10 000 random-walk, peak MiB", peak, "< 2048", big is not None and peak < 2048, quick))
    return found


def targets(results: dict, quick: bool) -> tuple[str, list[dict]]:
    """The issue's targets, each with its measured value and whether it is met."""
    found = scaling_targets(results, quick)
    for row in results["floor"]:
        name = f"Newton iteration / banded Cholesky+solve, {row['generator']}, M = {row['M']}"
        found.append(target(name, row["ratio"], "<= 10", row["ratio"] <= 10, quick))
    for generator in GENERATORS:
        row = next((r for r in results["peers"] if r["generator"] == generator and r["M"] == 1000), None)
        speed = row["speed-up"] if row else None
        met = speed is not None and speed >= 10
        if row and speed is None:  # no peer got there: at least the budget over our time, if one ran out of it
            least = row["budget s"] * 1e3 / row["ours ms"]
            timed_out = any(r["out of time"] for r in row["peers"].values())
            speed, met = (f"> {least:.3g}", least >= 10) if timed_out else ("no peer reached it", True)
        name = f"speed-up over the fastest SciPy peer, {generator}, M = 1000"
        found.append(target(name, speed, ">= 10", met, quick))
    slowest = max(row["slowest Newton solve ms"] for row in results["paper"])
    found.append(target("slowest Newton solve, paper cases (ms) [earlier issue]", slowest, "< 50", slowest < 50, quick))
    polar = next(r for r in results["evaluation"] if r["method"] == "polar")
    fps = polar["ours / this"]
    found.append(target("frames/s ours / polar [earlier issue]", fps, ">= 10", fps is not None and fps >= 10, quick))
    found += default_targets(results, quick)
    columns = [("target", "target"), ("measured", "measured"), ("goal", "goal"), ("", "status")]
    return table("Targets (issues: the optimiser on rough and large data; an honest solver)", columns, found), found


def default_targets(results: dict, quick: bool) -> list[dict]:
    """Issue #22 item 2: the default never loses to a baseline, and costs little."""
    found = []
    for row in results["defaults"]["summary"]:
        if row["ours"] == "default":
            name = f"default below {row['baseline']} (sets)"
            found.append(
                target(name, f"{row['ours below it']}/{row['sets']}", "all", row["ours below it"] == row["sets"], quick)
            )
    slowest = max(r["default ms"] for r in results["defaults"]["paper"])
    found.append(target("default call, slowest paper example (ms)", slowest, "<= 100", slowest <= 100, quick))
    rows = {(r["generator"], r["knots / interval"], r["M"]): r for r in results["scaling"]}
    for generator in GENERATORS:
        auto, fixed = rows.get((generator, "default", 10000)), rows.get((generator, 1, 10000))
        ratio = auto["total s"] / fixed["total s"] if auto and fixed else None
        name = f"default / 1-knot time, {generator}, M = 10 000"
        found.append(target(name, ratio, "<= 1.5", ratio is not None and ratio <= 1.5, quick))
    return found


# --- main ---------------------------------------------------------------------------------


def scaling_plan(quick: bool) -> dict[tuple[str, int], list[int]]:
    """Sizes of table 2 per (generator, knots per interval); M = 1 000 gives time(10 000)/time(1 000)."""
    if quick:
        return {(generator, knots): [20, 200] for generator in GENERATORS for knots in (1, 3, "default")}
    return {
        ("smooth", "default"): [200, 10000],
        ("random-walk", "default"): [200, 10000],
        ("smooth", 1): [200, 1000, 2000, 10000],
        ("random-walk", 1): [200, 1000, 2000, 10000],
        ("smooth", 3): [200, 1000, 2000, 10000],
        ("random-walk", 3): [200, 2000, 10000],
    }


def sections(quick: bool, repeats: int) -> list[tuple[str, object]]:
    return [
        ("paper", lambda: paper_cases(repeats)),
        ("scaling", lambda: scaling(scaling_plan(quick), repeats)),
        ("peers", lambda: peers([4, 30] if quick else [4, 100, 1000], repeats, 5.0 if quick else 120.0)),
        ("floor", lambda: floor([20] if quick else [200, 2000, 10000], repeats)),
        ("evaluation", lambda: evaluation(10_000 if quick else 1_000_000, repeats)),
        ("cold start", lambda: cold_start(200 if quick else 1000)),
        ("defaults", lambda: defaults(4 if quick else SETS, repeats)),
    ]


def _numba_version() -> str:
    try:
        import numba
    except ImportError:
        return "not installed (kernels off)"
    return numba.__version__


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes only (seconds, for CI)")
    parser.add_argument(
        "--json", default=str(Path(__file__).with_name("results.json")), help="where to write the tables"
    )
    parser.add_argument("--case", nargs=4, help=argparse.SUPPRESS)  # GENERATOR M KNOTS REPEATS: one row of table 2
    args = parser.parse_args(argv)
    if args.case:
        generator, count, knots, repeats = args.case
        knots = knots if knots == "default" else int(knots)
        print(json.dumps(scaling_case(generator, int(count), knots, int(repeats))))
        return 0
    quick = args.quick
    header = (
        f"affmotion {affmotion.__version__} benchmarks, {date.today()}, Python {platform.python_version()}, "
        f"NumPy {np.__version__}, SciPy {scipy.__version__}, numba {_numba_version()}, {platform.machine()}, "
        f"{os.cpu_count()} CPUs, "
        "BLAS pinned to 1 thread" + (", --quick" if quick else "")
    )
    print(header)
    results = {"header": header, "quick": quick}
    with threadpool_limits(limits=1, user_api="blas"):
        for name, run in sections(quick, 1 if quick else 3):
            text, records = run()
            print("\n" + text, flush=True)
            results[name] = records
    text, results["targets"] = targets(results, quick)
    print("\n" + text)
    Path(args.json).write_text(json.dumps(results, indent=1, allow_nan=False, default=str) + "\n")
    print(f"\nwritten to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
