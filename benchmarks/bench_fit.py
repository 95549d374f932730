"""Benchmark of motion fitting (``affmotion.fit_markers``) against the standard biomechanics pipeline.

Run ``python benchmarks/bench_fit.py`` (``--quick`` for small sizes, as CI
does; ``--json PATH``, default benchmarks/results_fit.json). BLAS is pinned to
one thread. The machine may be shared: timings are noisy.

Synthetic data with known truth: a smooth rigid motion (rotation vector and
translation from a few sinusoids of 0.3-2 Hz, a 1.2 m/s walk) of a cluster
of 4 markers (the pelvis: RASI, LASI, RPSI, LPSI, nearly coplanar) or 6, at
100 Hz for 10 s, Gaussian noise σ = 0.5, 1 or 2 mm per coordinate, and gaps of
5-50 frames (single markers; some overlap, so that two markers are left and
no per-frame rigid fit exists there).

Methods:
  ours    ``fit_markers(markers, times)`` with its defaults (R*, GCV), and its
          rigid output ``rigid_spline(result)`` (row "ours rigid": what
          ``affmotion fit --rigid`` writes; angular velocity from ``rigidify``);
  (a)     per-frame least-squares rigid fit (Kabsch / Söderkvist-Wedin, as
          ``Rotation.align_vectors``) on the markers seen, frames without one
          bridged by cubic interpolation, then a 4th-order zero-lag Butterworth
          low-pass at 6 Hz (2nd order, forward and backward: ``filtfilt``) of the
          positions and rotation vectors;
  (b)     the same poses (bridged the same way) smoothed by
          ``scipy.interpolate.make_smoothing_spline`` (GCV) per component (over
          the frames with a pose only, their uneven spacing makes SciPy's GCV
          choose a λ that flattens the signal, and so does a time axis in
          seconds: the abscissa is the frame number).
Every method's body is the same (``markers_body``, the Procrustes mean).

Measures: marker RMS error against the truth (the 3D distance, in mm and in
units of σ), outside the gaps and inside them (split by whether at least
three markers are seen there); angular-velocity RMS error
(rad/s; ours from the rigid projection's exact derivative, (a) and (b) from
central differences of their rotations); max |AᵀA − I| over the frames
(ours); seconds. Oracles for the gaps with fewer than three markers seen
(:func:`oracles`): C2 cubic interpolation of the true motion across them,
of the whole pose or of the twist about the two seen markers' line only.

Targets (the issue's): ours below the better of (a) and (b) on every case and
at most σ/2 outside gaps; inside gaps at most 3σ; 10⁵ frames of 4 markers in
under 20 s and time(10⁵)/time(10⁴) <= 12; the rigid projection at most 10 %
less accurate than the affine fit.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from datetime import date
from pathlib import Path

import numpy as np
from scipy.interpolate import make_interp_spline, make_smoothing_spline
from scipy.signal import butter, filtfilt
from scipy.spatial.transform import Rotation, RotationSpline
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "src"))

from affmotion import fit_markers, markers_body, rigidify
from affmotion.fitting import frame_rigid_fits, rigid_spline, twist_bridge

RATE = 100.0
PELVIS = np.array([[0.12, 0.06, 0.00], [-0.12, 0.06, 0.00], [0.045, -0.11, 0.025], [-0.045, -0.11, 0.025]])
CLUSTER6 = np.vstack([PELVIS, [[0.0, -0.05, 0.09], [0.08, -0.02, 0.07]]])


def truth(frames: int, seed: int):
    """Times, rotation matrices (T, 3, 3), translations (T, 3) and the rotation function's rotation vectors."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / RATE
    f = rng.uniform(0.3, 2.0, (3, 3))
    phase = rng.uniform(0, 2 * np.pi, (3, 3))
    amp = rng.uniform(0.05, 0.2, (3, 3))

    def rotvec(x):
        return (amp[..., None] * np.sin(2 * np.pi * f[..., None] * x + phase[..., None])).sum(1).T

    ft = rng.uniform(0.5, 2.0, (3, 2))
    at = rng.uniform(0.01, 0.05, (3, 2))
    pt = rng.uniform(0, 2 * np.pi, (3, 2))
    v = (at[..., None] * np.sin(2 * np.pi * ft[..., None] * t + pt[..., None])).sum(1).T
    v[:, 0] += 1.2 * t
    v[:, 2] += 0.95
    return t, rotvec, v


def angular_velocity(rotations: np.ndarray, dt: float) -> np.ndarray:
    """ω (T, 3) from rotations by central differences (one-sided at the ends): vee((R' Rᵀ))."""
    dr = np.gradient(rotations, dt, axis=0)
    w = dr @ np.swapaxes(rotations, 1, 2)
    return 0.5 * np.stack([w[:, 2, 1] - w[:, 1, 2], w[:, 0, 2] - w[:, 2, 0], w[:, 1, 0] - w[:, 0, 1]], 1)


def make_case(body: np.ndarray, sigma: float, frames: int, seed: int, gaps: bool = True):
    t, rotvec, v = truth(frames, seed)
    rotations = Rotation.from_rotvec(rotvec(t)).as_matrix()
    omega_true = _true_omega(rotvec, t)
    true = np.einsum("trc,kc->tkr", rotations, body) + v[:, None]
    rng = np.random.default_rng(seed + 1000)
    m = true + sigma * rng.normal(size=true.shape)
    gap = np.zeros(m.shape[:2], dtype=bool)
    if gaps:
        K = body.shape[0]
        count = max(3, frames // 150)
        for g in range(count):
            k = g % K
            length = int(rng.integers(5, 51))
            start = int(rng.integers(0, frames - length))
            gap[start : start + length, k] = True
            if g % 4 == 0:  # an overlapping gap: two markers lost at once for a while
                k2 = (k + 1) % K
                gap[start + length // 3 : start + length, k2] = True
    m[gap] = np.nan
    return t, m, true, gap, omega_true, rotations


def _true_omega(rotvec, t, h=1e-5):
    """Angular velocity of the true rotation, by a central difference of step h (error O(h²) ≈ 1e-10)."""
    r0 = Rotation.from_rotvec(rotvec(t)).as_matrix()
    rp = Rotation.from_rotvec(rotvec(t + h)).as_matrix()
    rm = Rotation.from_rotvec(rotvec(t - h)).as_matrix()
    w = (rp - rm) / (2 * h) @ np.swapaxes(r0, 1, 2)
    return 0.5 * np.stack([w[:, 2, 1] - w[:, 1, 2], w[:, 0, 2] - w[:, 2, 0], w[:, 1, 0] - w[:, 0, 1]], 1)


def unwrap_rotvecs(rv: np.ndarray) -> np.ndarray:
    """Rotation vectors made continuous (each the equivalent one nearest its predecessor)."""
    rv = rv.copy()
    for i in range(1, len(rv)):
        a = np.linalg.norm(rv[i])
        if a > 1e-12:
            alt = rv[i] * (1 - 2 * np.pi / a)
            if np.linalg.norm(alt - rv[i - 1]) < np.linalg.norm(rv[i] - rv[i - 1]):
                rv[i] = alt
    return rv


def baseline(m: np.ndarray, t: np.ndarray, body: np.ndarray, kind: str):
    """(a) Kabsch + Butterworth 6 Hz or (b) Kabsch + make_smoothing_spline: rotations (T, 3, 3), positions (T, 3)."""
    w = np.all(np.isfinite(m), axis=2).astype(float)
    poses, valid = frame_rigid_fits(np.where(w[..., None] > 0, m, 0.0), w, body)
    rv = unwrap_rotvecs(Rotation.from_matrix(poses[valid, :, :3]).as_rotvec())
    signal = np.concatenate([poses[valid, :, 3], rv], axis=1)
    full = make_interp_spline(t[valid], signal, k=3)(t)  # frames without a pose: bridged
    if kind == "a":
        b, a = butter(2, 6.0 / (RATE / 2))
        out = filtfilt(b, a, full, axis=0)
    else:
        # On the whole frame grid, in frame numbers: over the frames with a pose only (uneven
        # spacing), or in seconds, SciPy's GCV search misses its optimum and flattens the signal.
        frame = np.arange(t.size, dtype=float)
        out = np.stack([make_smoothing_spline(frame, full[:, j])(frame) for j in range(6)], axis=1)
    return Rotation.from_rotvec(out[:, 3:]).as_matrix(), out[:, :3], int((~valid).sum())


def rms(x: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(x**2))) if x.size else None


def ratio(x: float | None, sigma: float) -> float | None:
    return None if x is None else x / sigma


def run_case(name: str, body: np.ndarray, sigma: float, frames: int, seed: int) -> list[dict]:
    t, m, true, gap, omega_true, _ = make_case(body, sigma, frames, seed)
    est_body = markers_body(m)
    rows = []
    start = time.perf_counter()
    result = fit_markers(m, t)
    ours_s = time.perf_counter() - start
    positions = result.motion.apply(result.body, t)
    rigid = rigidify(result.motion)
    a = result.motion.linear(t)
    deviation = float(np.abs(np.swapaxes(a, 1, 2) @ a - np.eye(3)).max())
    u, du = rigid.linear(t), rigid.linear(t, 1)
    wv = du @ np.swapaxes(u, 1, 2)
    omega = 0.5 * np.stack([wv[:, 2, 1] - wv[:, 1, 2], wv[:, 0, 2] - wv[:, 2, 0], wv[:, 1, 0] - wv[:, 0, 1]], 1)
    start = time.perf_counter()
    rigid_fit = rigid_spline(result)  # what `affmotion fit --rigid` writes
    rigid_s = ours_s + time.perf_counter() - start
    ar = rigid_fit.linear(t)
    estimates = {
        "ours": (positions, omega, ours_s, deviation),
        "ours rigid": (
            rigid_fit.apply(result.body, t),
            omega,
            rigid_s,
            float(np.abs(np.swapaxes(ar, 1, 2) @ ar - np.eye(3)).max()),
        ),
    }
    few = (~gap).sum(axis=1) < 3  # frames with fewer than three markers: no per-frame rigid fit
    for kind, label in (("a", "(a) Kabsch+Butterworth"), ("b", "(b) Kabsch+smoothing spline")):
        start = time.perf_counter()
        rotations, translation, missing = baseline(m, t, est_body, kind)
        seconds = time.perf_counter() - start
        pos = np.einsum("trc,kc->tkr", rotations, est_body) + translation[:, None]
        estimates[label] = (pos, angular_velocity(rotations, 1 / RATE), seconds, None)
        no_pose = missing
    for label, (pos, om, seconds, dev) in estimates.items():
        error = np.linalg.norm(pos - true, axis=2)
        rows.append(
            {
                "case": name,
                "method": label,
                "frames": frames,
                "sigma mm": 1e3 * sigma,
                "outside mm": 1e3 * rms(error[~gap]),
                "outside / sigma": rms(error[~gap]) / sigma,
                "gaps mm": ratio(rms(error[gap]), 1e-3),
                "gaps / sigma": ratio(rms(error[gap]), sigma),
                "gaps, >=3 seen / sigma": ratio(rms(error[gap & ~few[:, None]]), sigma),
                "gaps, <3 seen / sigma": ratio(rms(error[gap & few[:, None]]), sigma),
                "omega rad/s": rms(np.linalg.norm(om - omega_true, axis=1)),
                "max |AtA-I|": dev,
                "s": seconds,
                "frames without a pose": None if label.startswith("ours") else no_pose,
                "converged": bool(result.converged) if label.startswith("ours") else None,
            }
        )
    return rows


def oracles(name: str, body: np.ndarray, sigma: float, frames: int, seed: int) -> dict:
    """What C2 cubic interpolation of the TRUE motion achieves where fewer than three markers are seen.

    "pose": the whole rigid pose interpolated across (``RotationSpline`` of the rotations and
    ``make_interp_spline`` of the translations through every frame with three markers or more);
    "twist": only what the seen markers do not show, the rotation about the line through two seen
    markers, interpolated (``twist_bridge`` on the true poses, from the 10 frames on each side), the
    rest of the pose exact; frames with one seen take the rotation of "pose" (that marker exact), with
    none seen the whole "pose". No noise:
    the error is the interpolation's alone, a floor for a method bridging the twist from the frames around.
    """
    t, _m, true, gap, _, rotations = make_case(body, sigma, frames, seed)
    _, _, v = truth(frames, seed)
    seen = ~gap
    few = seen.sum(axis=1) < 3
    row = {"case": name, "sigma mm": 1e3 * sigma, "frames with < 3 seen": int(few.sum())}
    if not few.any():
        return row | {"pose / sigma": None, "twist / sigma": None}
    valid = ~few
    inside = few & (t > t[valid][0]) & (t < t[valid][-1])
    poses = np.concatenate([rotations, v[..., None]], axis=2)
    interpolated = poses.copy()
    interpolated[inside, :, :3] = RotationSpline(t[valid], Rotation.from_matrix(rotations[valid]))(
        t[inside]
    ).as_matrix()
    interpolated[inside, :, 3] = make_interp_spline(t[valid], v[valid], k=3)(t[inside])
    twisted = twist_bridge(poses, valid, seen, body, t)
    one = seen.sum(axis=1) == 1  # the seen marker exact, the rotation interpolated
    twisted[one] = interpolated[one]
    k = np.argmax(seen[one], axis=1)
    twisted[one, :, 3] = true[one, k] - np.einsum("trc,tc->tr", interpolated[one, :, :3], body[k])
    none = seen.sum(axis=1) == 0
    twisted[none] = interpolated[none]
    homog = np.concatenate([body, np.ones((body.shape[0], 1))], axis=1)
    where = gap & inside[:, None]
    for key, p in (("pose / sigma", interpolated), ("twist / sigma", twisted)):
        error = np.linalg.norm(np.einsum("trc,kc->tkr", p, homog) - true, axis=2)
        row[key] = rms(error[where]) / sigma
    return row


def scaling(frames: int, seed: int = 99) -> dict:
    t, m, _, _, _, _ = make_case(PELVIS, 0.001, frames, seed)
    start = time.perf_counter()
    result = fit_markers(m, t)
    seconds = time.perf_counter() - start
    return {
        "frames": frames,
        "markers": 4,
        "s": seconds,
        "control points": int(result.motion.coefficients.shape[0]),
        "newton steps": result.iterations,
        "converged": bool(result.converged),
    }


def table(rows: list[dict], columns: list[str]) -> str:
    def cell(v):
        if v is None:
            return "-"
        if isinstance(v, float):
            return f"{v:.3g}"
        return str(v)

    widths = [max(len(c), *(len(cell(r[c])) for r in rows)) for c in columns]
    lines = ["  ".join(c.ljust(w) for c, w in zip(columns, widths))]
    lines += ["  ".join(cell(r[c]).ljust(w) for c, w in zip(columns, widths)) for r in rows]
    return "\n".join(lines)


def targets(cases: list[dict], scale: list[dict], quick: bool) -> list[dict]:
    found = []
    by_case: dict[str, dict[str, dict]] = {}
    for row in cases:
        by_case.setdefault(row["case"], {})[row["method"]] = row
    worst_margin = max(
        c["ours"]["outside mm"]
        / min(c["(a) Kabsch+Butterworth"]["outside mm"], c["(b) Kabsch+smoothing spline"]["outside mm"])
        for c in by_case.values()
    )
    found.append(
        _target(
            "ours below the better of (a), (b) outside gaps, every case (worst ours/best)",
            worst_margin,
            "< 1",
            worst_margin < 1,
        )
    )
    worst = max(c["ours"]["outside / sigma"] for c in by_case.values())
    found.append(_target("ours outside gaps, worst case (RMS 3D error / sigma)", worst, "<= 0.5", worst <= 0.5))
    worst_gap = max(c["ours"]["gaps, >=3 seen / sigma"] or 0.0 for c in by_case.values())
    found.append(
        _target(
            "ours inside gaps (<= 50 frames, >= 3 markers seen), worst case (/ sigma)",
            worst_gap,
            "<= 3",
            worst_gap <= 3,
        )
    )
    worst_few = max(c["ours"]["gaps, <3 seen / sigma"] or 0.0 for c in by_case.values())
    found.append(
        _target(
            "ours inside gaps where < 3 markers are seen (no frame for (a), (b)), worst case",
            worst_few,
            "<= 3",
            worst_few <= 3,
        )
    )
    loss = max(c["ours rigid"]["outside mm"] / c["ours"]["outside mm"] - 1 for c in by_case.values())
    found.append(_target("rigid projection's loss against the affine fit, worst case", loss, "<= 0.10", loss <= 0.10))
    big = [s for s in scale if s["frames"] == 100_000]
    small = [s for s in scale if s["frames"] == 10_000]
    if quick or not big:
        found.append(
            {"target": "10^5 frames of 4 markers (s)", "measured": None, "goal": "< 20", "status": "n/a (quick)"}
        )
        found.append({"target": "time(10^5) / time(10^4)", "measured": None, "goal": "<= 12", "status": "n/a (quick)"})
    else:
        found.append(_target("10^5 frames of 4 markers (s)", big[0]["s"], "< 20", big[0]["s"] < 20))
        ratio = big[0]["s"] / small[0]["s"]
        found.append(_target("time(10^5) / time(10^4)", ratio, "<= 12", ratio <= 12))
    return found


def _target(name, measured, goal, met):
    return {"target": name, "measured": float(measured), "goal": goal, "status": "met" if met else "MISSED"}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes only (seconds, for CI)")
    parser.add_argument("--json", default=str(Path(__file__).with_name("results_fit.json")), help="output file")
    args = parser.parse_args(argv)
    quick = args.quick
    results: dict = {
        "date": date.today().isoformat(),
        "machine": f"{platform.machine()} {platform.python_version()}, BLAS pinned to 1 thread",
        "quick": quick,
    }
    frames = 400 if quick else 1000
    cases, bounds = [], []
    grid = (
        [("pelvis4", PELVIS, 1.0)]
        if quick
        else [(name, body, s) for name, body in (("pelvis4", PELVIS), ("cluster6", CLUSTER6)) for s in (0.5, 1.0, 2.0)]
    )
    with threadpool_limits(limits=1, user_api="blas"):
        for i, (name, body, s) in enumerate(grid):
            cases += run_case(f"{name} σ={s:g}mm", body, 1e-3 * s, frames, seed=i)
            bounds.append(oracles(f"{name} σ={s:g}mm", body, 1e-3 * s, frames, seed=i))
        scale = [scaling(n) for n in ((1_500, 12_000) if quick else (10_000, 100_000))]
    results["cases"], results["scaling"], results["oracles"] = cases, scale, bounds
    results["targets"] = targets(cases, scale, quick)
    print("1. Accuracy against the truth (synthetic clusters, 100 Hz)")
    print(
        table(
            cases,
            [
                "case",
                "method",
                "outside mm",
                "outside / sigma",
                "gaps, >=3 seen / sigma",
                "gaps, <3 seen / sigma",
                "omega rad/s",
                "max |AtA-I|",
                "s",
            ],
        )
    )
    print("\n1b. Oracles inside gaps with < 3 markers seen: C2 cubic interpolation of the true motion (no noise)")
    print(table(bounds, ["case", "frames with < 3 seen", "pose / sigma", "twist / sigma"]))
    print("\n2. Scaling (4 markers, σ = 1 mm, gaps)")
    print(table(scale, ["frames", "markers", "s", "control points", "newton steps", "converged"]))
    print("\nTargets")
    print(table(results["targets"], ["target", "measured", "goal", "status"]))
    Path(args.json).write_text(json.dumps(results, indent=1, allow_nan=False, default=_json_value) + "\n")
    return 0


def _json_value(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return str(value)


if __name__ == "__main__":
    sys.exit(main())
