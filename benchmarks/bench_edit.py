"""Benchmark of interactive editing: ``EditSession.move`` after small random moves, and the structural edits.

Run ``python benchmarks/bench_edit.py``; ``--quick`` runs a few moves only (CI
uses it to keep the script working; its timings are not judged). Prints
tables and writes them as JSON (``--json PATH``, default
benchmarks/results_edit.json): one list of records per table, and ``targets``.

1. Move: on the built-in examples fig3, fig4 (four keyframes, 2D and 3D) and
   fig6, fig7 (five abruptly changing keyframes, centripetal parameters), with
   the example's objective (R*) at 3 knots per interval, a session makes one
   random small move after another, like the mouse events of a drag: a random
   keyframe's linear part L becomes R L diag(exp(ε)) — R a rotation by
   N(0, 0.02²) rad (about 1°; in 3D a rotation vector of that spread per
   axis), ε ~ N(0, 0.01²) per axis (1 % stretches) — and its translation moves
   by N(0, (0.01·extent)²) per axis, where extent is the largest distance of
   the keyframes' origins. Each move's wall time (``EditSession.move``,
   everything included: the predictor, the Newton steps, the lower bound) is
   measured with ``time.perf_counter``; the table gives its median, 99th
   percentile and maximum, the Newton steps (median and maximum), whether
   every move converged, and the largest keyframe error of all returned
   motions, ``max |motion(t_i) - K_i|``. ``build ms`` is the session's
   construction (the whole pipeline, loading the compiled kernels).
   ``optimize ms`` is, for comparison, the median of a warm-started
   ``affmotion.optimize(last motion, moved keyframes, objective)`` on the
   same kind of moves — what an editor without a session does (the issue
   measured 11.6 / 14.6 / 16.1 / 25.6 ms).
2. Structural edits: one ``insert`` (a keyframe in the middle of the first
   interval), ``remove`` of it, ``retime`` (the times stretched by 1.1), an
   ``undo`` and a ``redo``, each timed once: they rebuild with the whole
   pipeline (undo and redo only restore a state).
3. Many keyframes, as the editor moves them (issue #23): M = 2000 keyframes of
   a random walk (``long_keyframes``: rotations N(0, 0.3²) rad a step, 10 %
   stretches, unit steps), 1 knot per interval, R*, in 2D and 3D. Ten drags of
   random keyframes, each 20 moves like mouse events (the linear part turned by
   N(0, 0.02²) rad and stretched 1 %, the origin moved N(0, 0.03²) per axis),
   each move ``EditSession.move(..., merge=True, settle=False)``: the window of
   keyframes around the move re-optimised (what the editor shows at once).
   ``move`` median / p90 are over all moves but the first of each drag (which
   also sets up its window: ``first ms``); ``settle ms`` is the median of
   ``settle()`` after each drag (the whole problem, what the editor finishes in
   the background); ``full ms`` the median of one settled ``move`` of another
   session to the drag's final keyframe value (the editor without windows), and
   ``value diff max`` / ``min`` the largest and smallest relative difference
   (settled − full) / full of the values after each drag: at rest the motion is
   the whole problem's optimum, no worse than a settled move's (R* is not
   convex: a negative difference is another, lower local optimum).

Targets (issue #14): median ≤ 4 ms and 99th percentile ≤ 16 ms on fig3 and
fig4, median ≤ 16 ms on fig6 and fig7, every motion meeting all keyframes to
1e-12 and converged. Issue #23: the move median ≤ 16 ms at M = 2000 (2D and
3D), the settled value no more than 1e-9 above a settled move's, every motion
meeting the keyframes to 1e-11 (--quick: M = 200, two drags). With ``--quick`` the timing targets read "n/a (quick)".
BLAS is pinned to one thread by the session itself. The machine may be
shared with other work: expect noise, worst in the maxima.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np
import scipy
from scipy.spatial.transform import Rotation

import affmotion
from affmotion import EditSession, Keyframes, examples, optimize

CASES = ("fig3", "fig4", "fig6", "fig7")
KNOTS_PER_INTERVAL = 3


def cell(value: object) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) < 1e-2 or abs(value) >= 1e4 else f"{value:.2f}"
    return str(value)


def table(title: str, columns: list[str], records: list[dict]) -> str:
    cells = [columns] + [[cell(record.get(c)) for c in columns] for record in records]
    widths = [max(len(row[i]) for row in cells) for i in range(len(columns))]
    return "\n".join([title] + ["  ".join(c.rjust(w) for c, w in zip(row, widths)) for row in cells])


def example_keyframes(name: str) -> tuple[Keyframes, affmotion.Objective]:
    ex = examples.get(name)
    return ex.keyframes.with_times(ex.options.get("times", "uniform")), ex.objective


class SmallMoves:
    """Random small moves of random keyframes, each from the keyframe's current value (see the docstring)."""

    def __init__(self, keyframes: Keyframes, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        origins = keyframes.translation
        self.extent = float(np.max(np.linalg.norm(origins[:, None] - origins[None], axis=-1)))
        self.count, self.dim = len(keyframes), keyframes.dim

    def __call__(self, keyframes: Keyframes) -> tuple[int, np.ndarray, np.ndarray]:
        i = int(self.rng.integers(self.count))
        return (i, *small_move(self.rng, keyframes, i, 0.01 * self.extent))


def small_move(rng: np.random.Generator, keys: Keyframes, i: int, shift: float) -> tuple[np.ndarray, np.ndarray]:
    """Keyframe i's linear part turned by N(0, 0.02²) rad (per axis in 3D) and stretched by 1 % per axis,
    its origin moved by N(0, shift²) per axis."""
    d = keys.dim
    if d == 2:
        a = rng.normal(0.0, 0.02)
        rotation = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    else:
        rotation = Rotation.from_rotvec(rng.normal(0.0, 0.02, 3)).as_matrix()
    linear = rotation @ keys.linear[i] @ np.diag(np.exp(rng.normal(0.0, 0.01, d)))
    return linear, keys.translation[i] + rng.normal(0.0, shift, d)


def moved(keyframes: Keyframes, i: int, linear: np.ndarray, translation: np.ndarray) -> Keyframes:
    lin, trans = keyframes.linear.copy(), keyframes.translation.copy()
    lin[i], trans[i] = linear, translation
    return Keyframes(linear=lin, translation=trans, times=keyframes.times)


def move_case(name: str, moves: int, baseline_moves: int) -> dict:
    keys, objective = example_keyframes(name)
    started = time.perf_counter()
    session = EditSession(keys, objective, knots_per_interval=KNOTS_PER_INTERVAL)
    build = time.perf_counter() - started
    steps = SmallMoves(keys, seed=14)
    times, iterations, converged, error = [], [], True, 0.0
    for _ in range(moves):
        i, linear, translation = steps(session.keyframes)
        started = time.perf_counter()
        motion = session.move(i, linear=linear, translation=translation)
        times.append(time.perf_counter() - started)
        iterations.append(session.iterations)
        converged = converged and session.converged
        current = session.keyframes
        error = max(error, float(np.abs(motion(current.times) - current.matrices).max()))
    # The same kind of moves, warm-started optimize without a session.
    keys_now, motion_now = keys, EditSession(keys, objective, KNOTS_PER_INTERVAL).motion
    steps = SmallMoves(keys, seed=14)
    baseline = []
    for _ in range(baseline_moves):
        keys_now = moved(keys_now, *steps(keys_now))
        started = time.perf_counter()
        motion_now = optimize(motion_now, keys_now, objective).motion
        baseline.append(time.perf_counter() - started)
    ms = np.array(times) * 1e3
    return {
        "example": name,
        "M": len(keys),
        "d": keys.dim,
        "moves": moves,
        "median ms": float(np.median(ms)),
        "p99 ms": float(np.percentile(ms, 99)),
        "max ms": float(ms.max()),
        "its median": float(np.median(iterations)),
        "its max": int(max(iterations)),
        "converged": bool(converged),
        "keyframe error": error,
        "build ms": build * 1e3,
        "optimize ms": float(np.median(baseline) * 1e3) if baseline else None,
    }


def structural_case(name: str) -> dict:
    keys, objective = example_keyframes(name)
    session = EditSession(keys, objective, knots_per_interval=KNOTS_PER_INTERVAL)
    t = keys.times
    record = {"example": name}

    def timed(column, function):
        started = time.perf_counter()
        function()
        record[column] = (time.perf_counter() - started) * 1e3

    middle = 0.5 * (t[0] + t[1])
    timed("insert ms", lambda: session.insert(middle, session.motion(middle)))
    timed("remove ms", lambda: session.remove(1))
    timed("retime ms", lambda: session.retime(1.1 * session.keyframes.times))
    timed("undo ms", session.undo)
    timed("redo ms", session.redo)
    record["converged"] = session.converged
    return record


def long_keyframes(count: int, dim: int, seed: int = 3) -> Keyframes:
    """``count`` keyframes of a random walk, one time unit apart (the editor tests take theirs from here)."""
    rng = np.random.default_rng(seed)
    if dim == 2:
        angles = np.cumsum(rng.normal(0, 0.3, count))
        linear = np.stack([[[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]] for a in angles])
    else:
        linear = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.3, (count, 3)), axis=0)).as_matrix()
    linear = linear * np.exp(rng.normal(0, 0.1, (count, 1, dim)))
    translation = np.cumsum(rng.normal(0, 1, (count, dim)), axis=0)
    return Keyframes(linear=linear, translation=translation, times=np.arange(count, dtype=float))


def long_case(dim: int, count: int, drags: int, moves: int) -> dict:
    keys = long_keyframes(count, dim)
    started = time.perf_counter()
    session = EditSession(keys, knots_per_interval=1)
    build = time.perf_counter() - started
    reference = EditSession(keys, knots_per_interval=1)
    rng = np.random.default_rng(23)
    times, first, settles, full, diffs, error, converged = [], [], [], [], [], 0.0, True
    for _ in range(drags):
        i = int(rng.integers(count))
        for k in range(moves):
            linear, translation = small_move(rng, session.keyframes, i, 0.03)
            started = time.perf_counter()
            motion = session.move(i, linear=linear, translation=translation, merge=True, settle=False)
            (first if k == 0 else times).append(time.perf_counter() - started)
            current = session.keyframes
            error = max(
                error,
                float(
                    np.abs(
                        motion(current.times[max(0, i - 12) : i + 13]) - current.matrices[max(0, i - 12) : i + 13]
                    ).max()
                ),
            )
        started = time.perf_counter()
        session.settle()
        settles.append(time.perf_counter() - started)
        started = time.perf_counter()
        reference.move(i, session.keyframes.matrices[i])
        full.append(time.perf_counter() - started)
        converged = converged and session.converged and reference.converged
        diffs.append((session.value - reference.value) / reference.value)
        error = max(error, float(np.abs(session.motion(session.keyframes.times) - session.keyframes.matrices).max()))
    ms = np.array(times) * 1e3
    return {
        "d": dim,
        "M": count,
        "moves": len(times) + len(first),
        "move median ms": float(np.median(ms)),
        "move p90 ms": float(np.percentile(ms, 90)),
        "first ms": float(np.median(first) * 1e3),
        "settle ms": float(np.median(settles) * 1e3),
        "full ms": float(np.median(full) * 1e3),
        "value diff max": max(diffs),
        "value diff min": min(diffs),
        "keyframe error": error,
        "converged": bool(converged),
        "build s": build,
    }


def long_targets(records: list[dict], quick: bool) -> list[dict]:
    found = []
    for r in records:
        name = f"M={r['M']} {r['d']}D"
        found.append(
            target(f"{name} move median ms", r["move median ms"], "<= 16", r["move median ms"] <= 16, True, quick)
        )
        worst = r["value diff max"]
        found.append(target(f"{name} settled no worse than a full move", worst, "<= 1e-9", worst <= 1e-9, False, quick))
        found.append(
            target(
                f"{name} keyframe error", r["keyframe error"], "<= 1e-11", r["keyframe error"] <= 1e-11, False, quick
            )
        )
        found.append(target(f"{name} every settle converged", r["converged"], "yes", r["converged"], False, quick))
    return found


def target(name: str, measured: float | bool, goal: str, met: bool, timing: bool, quick: bool) -> dict:
    status = "n/a (quick)" if timing and quick else ("met" if met else "MISSED")
    return {"target": name, "measured": measured, "goal": goal, "status": status}


def targets(moves: list[dict], quick: bool) -> list[dict]:
    found = []
    for record in moves:
        name = record["example"]
        fast = name in ("fig3", "fig4")
        limit = 4.0 if fast else 16.0
        found.append(
            target(
                f"{name} move median ms",
                record["median ms"],
                f"<= {limit:g}",
                record["median ms"] <= limit,
                True,
                quick,
            )
        )
        if fast:
            found.append(
                target(f"{name} move p99 ms", record["p99 ms"], "<= 16", record["p99 ms"] <= 16.0, True, quick)
            )
        found.append(
            target(
                f"{name} keyframe error",
                record["keyframe error"],
                "<= 1e-12",
                record["keyframe error"] <= 1e-12,
                False,
                quick,
            )
        )
        found.append(
            target(f"{name} every move converged", record["converged"], "yes", record["converged"], False, quick)
        )
    return found


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a few moves only (seconds, for CI)")
    parser.add_argument(
        "--json", default=str(Path(__file__).with_name("results_edit.json")), help="where to write the tables"
    )
    args = parser.parse_args(argv)
    quick = args.quick
    header = (
        f"affmotion {affmotion.__version__} editing benchmark, {date.today()}, Python {platform.python_version()}, "
        f"NumPy {np.__version__}, SciPy {scipy.__version__}, {platform.machine()}, {os.cpu_count()} CPUs"
        + (", --quick" if quick else "")
    )
    print(header)
    moves = [move_case(name, 20 if quick else 1000, 5 if quick else 100) for name in CASES]
    columns = list(moves[0])
    print(
        "\n"
        + table(
            f"1. Move: EditSession.move after small random moves, {KNOTS_PER_INTERVAL} knots per interval",
            columns,
            moves,
        )
    )
    structural = [structural_case(name) for name in CASES]
    print("\n" + table("2. Structural edits (each timed once)", list(structural[0]), structural))
    count, drags = (200, 2) if quick else (2000, 10)
    long = [long_case(dim, count, drags, 20) for dim in (2, 3)]
    print(
        "\n"
        + table(
            f"3. Many keyframes: EditSession.move(settle=False) in drags, M = {count}, 1 knot per interval",
            list(long[0]),
            long,
        )
    )
    found = targets(moves, quick) + long_targets(long, quick)
    print("\n" + table("Targets", ["target", "measured", "goal", "status"], found))
    results = {
        "header": header,
        "quick": quick,
        "move": moves,
        "structural": structural,
        "long": long,
        "targets": found,
    }
    Path(args.json).write_text(json.dumps(results, indent=1, allow_nan=False) + "\n")
    print(f"\nwritten to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
