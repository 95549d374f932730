"""Benchmark of batch runs (affmotion.batch): throughput on 1 and 2 workers, per-task overhead, large files.

Run ``python benchmarks/bench_batch.py`` (``--quick``: small sizes, which CI
runs to keep the script working). Prints the tables and writes them as JSON
(``--json PATH``, default benchmarks/results_batch.json).

1. Throughput: 200 paper-size keyframe files (3D, 6 keyframes each, the
   ``smooth`` generator of bench.py with seeds 0..199), ``affmotion optimize``'s
   default options. ``loop`` is a plain Python loop over the same files in a
   process of its own (a spawned child, as a worker is) doing the same work per file (:func:`affmotion.batch.process_one`:
   read, hash, optimise, write atomically); ``1 worker`` and ``2 workers`` are
   :func:`affmotion.batch.run` on a LocalCluster of that many worker processes
   (one thread each), report writing included, cluster start-up not (it is its
   own column). Every worker has run one file before the timing (imports),
   as the loop's process has. Each time is the best of ``REPEATS`` runs into
   fresh folders, the three interleaved. ``task CPU ms`` is the CPU time of
   the task's thread per file (``BatchEntry.cpu_seconds``, best run's mean):
   what the work costs where it runs, which the load of other jobs on the
   machine does not inflate as it does the wall times.
2. Large: 20 files of 2 000 keyframes (``smooth``), 2 workers: wall time, the
   per-file times, and the peak resident memory of each worker process (its
   ``ru_maxrss`` read after each of its tasks; the largest).

Targets (issue #15): throughput with 2 workers >= 1.7 x that of 1 worker;
per-task overhead of 1 worker against the loop <= 15 %; the large batch
completes (every output written). Their status is from the best times; beside
each, the median over the repeats of the ratio within a repeat ("paired
median"), which one lucky run of a loaded machine moves less. The machine may be shared with other jobs:
expect noise, the 2-worker speed-up above all (2 workers need 2 idle cores).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing
import os
import platform
import shutil
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from datetime import date
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from affmotion import batch
from affmotion.io import save_keyframes
from bench import smooth_keyframes

DEFAULT_JSON = Path(__file__).resolve().parent / "results_batch.json"
REPEATS = 5
SPEEDUP_GOAL = 1.7
OVERHEAD_GOAL = 0.15


def make_files(folder: Path, count: int, keyframes: int) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    return [save_keyframes(smooth_keyframes(keyframes, seed=i), folder / f"k{i:04d}.json") for i in range(count)]


def plain_loop(files: list[Path], out: Path, options: dict) -> tuple[float, float]:
    """The same work per file as a batch task, in a plain Python loop: wall seconds, mean CPU seconds per file."""
    out.mkdir(parents=True)
    start, cpu = time.perf_counter(), []
    for path in files:  # process_one holds BLAS to one thread, as on a worker
        entry = batch.process_one("optimize", str(path), str(out / f"{path.stem}.motion.json"), options)
        assert entry["status"] != "failed", entry["error"]
        cpu.append(entry["cpu_seconds"])
    return time.perf_counter() - start, sum(cpu) / len(cpu)


def batch_run(files: list[Path], out: Path, client) -> tuple[float, float, batch.BatchReport]:
    """Wall seconds of a batch run, the mean CPU seconds of its tasks, the report."""
    start = time.perf_counter()
    report = batch.run(files, out_dir=out, client=client, force=True)
    seconds = time.perf_counter() - start
    assert all(e.status != "failed" for e in report.entries), [e.error for e in report.entries if e.error][:3]
    return seconds, sum(e.cpu_seconds for e in report.entries) / len(report.entries), report


def warm(client, path: Path, scratch: Path, options: dict) -> None:
    """Every worker runs one file first (imports, first calls), as the loop's process does before its timing."""

    def one(input_path: str, folder: str) -> None:
        batch.process_one("optimize", input_path, os.path.join(folder, f"warm-{os.getpid()}.motion.json"), options)

    client.run(one, str(path), str(scratch))


def throughput(files: list[Path], scratch: Path, repeats: int) -> list[dict]:
    """The loop, 1 worker and 2 workers, interleaved in every repeat (the machine's load changes), best of each."""
    options = batch.TASKS["optimize"].options_from_kwargs({})
    with contextlib.ExitStack() as stack:
        clients, startup = {}, {0: 0.0}
        for workers in (1, 2):
            start = time.perf_counter()
            clients[workers] = stack.enter_context(batch.local_client(workers))
            startup[workers] = time.perf_counter() - start
            warm(clients[workers], files[0], scratch, options)
        # The loop runs in a process of its own, as a worker does: in this one the clusters' schedulers
        # (threads of this process) would take the GIL from it.
        pool = stack.enter_context(ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn")))
        pool.submit(plain_loop, files[:3], scratch / "warm-loop", options).result()
        walls: dict[int, list[float]] = {0: [], 1: [], 2: []}
        cpus: dict[int, list[float]] = {0: [], 1: [], 2: []}
        for r in range(repeats):
            wall, cpu = pool.submit(plain_loop, files, scratch / f"loop{r}", options).result()
            walls[0].append(wall)
            cpus[0].append(cpu)
            for workers, client in clients.items():
                wall, cpu, _ = batch_run(files, scratch / f"w{workers}-{r}", client)
                walls[workers].append(wall)
                cpus[workers].append(cpu)
    records = []
    for workers, name in ((0, "loop (own process)"), (1, "1 worker"), (2, "2 workers")):
        wall = min(walls[workers])
        records.append(
            {
                "run": name,
                "workers": workers,
                "files": len(files),
                "startup s": startup[workers],
                "wall s": wall,
                "files / s": len(files) / wall,
                "ms / file": 1e3 * wall / len(files),
                "vs loop": wall / min(walls[0]),
                "task CPU ms": 1e3 * min(cpus[workers]),
                "task CPU vs loop": min(cpus[workers]) / min(cpus[0]),
                "all runs s": walls[workers],
            }
        )
    return records


def large(files: list[Path], scratch: Path) -> list[dict]:
    start = time.perf_counter()
    with batch.local_client(2) as client:
        startup = time.perf_counter() - start
        wall, _, report = batch_run(files, scratch / "large", client)
    peaks: dict[str, float] = {}
    for e in report.entries:
        peaks[e.worker] = max(peaks.get(e.worker, 0.0), e.peak_mib)
    seconds = [e.seconds for e in report.entries]
    return [
        {
            "files": len(files),
            "keyframes / file": None,
            "workers": 2,
            "startup s": startup,
            "wall s": wall,
            "s / file (median)": sorted(seconds)[len(seconds) // 2],
            "s / file (max)": max(seconds),
            "outputs written": sum(e.output is not None and Path(e.output).is_file() for e in report.entries),
            "converged": sum(bool(e.converged) for e in report.entries),
            "peak MiB per worker": sorted(peaks.values()),
        }
    ]


def cell(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.3g}" if abs(value) < 1e4 else f"{value:.0f}"
    if isinstance(value, list):
        return ", ".join(cell(v) for v in value)
    return str(value)


def table(title: str, records: list[dict]) -> str:
    keys = list(records[0])
    rows = [keys] + [[cell(r[k]) for k in keys] for r in records]
    widths = [max(len(row[i]) for row in rows) for i in range(len(keys))]
    lines = [title] + ["  ".join(text.rjust(w) for text, w in zip(row, widths)) for row in rows]
    return "\n".join(lines)


def targets(throughput_records: list[dict], large_records: list[dict], quick: bool) -> list[dict]:
    loop, one, two = (next(r for r in throughput_records if r["workers"] == w) for w in (0, 1, 2))
    speedup = one["wall s"] / two["wall s"]
    overhead = one["wall s"] / loop["wall s"] - 1
    # The runs were interleaved: the median of the ratios within a repeat is less at the mercy of one lucky run.
    paired_speedup = statistics.median(a / b for a, b in zip(one["all runs s"], two["all runs s"]))
    paired_overhead = statistics.median(a / b for a, b in zip(one["all runs s"], loop["all runs s"])) - 1
    big = large_records[0]
    complete = big["outputs written"] == big["files"]

    def status(ok: bool) -> str:
        return "n/a (quick)" if quick else ("met" if ok else "MISSED")

    return [
        {
            "target": f"throughput 2 workers / 1 worker ({one['files']} paper-size files)",
            "measured": f"{speedup:.2f} (paired median {paired_speedup:.2f})",
            "goal": f">= {SPEEDUP_GOAL}",
            "status": status(speedup >= SPEEDUP_GOAL),
        },
        {
            "target": "per-task overhead, 1 worker vs plain loop",
            "measured": f"{100 * overhead:.1f} % (paired median {100 * paired_overhead:.1f} %)",
            "goal": f"<= {100 * OVERHEAD_GOAL:.0f} %",
            "status": status(overhead <= OVERHEAD_GOAL),
        },
        {
            "target": f"{big['files']} files of {big['keyframes / file']} keyframes complete",
            "measured": f"{big['outputs written']}/{big['files']} written, peak "
            f"{max(big['peak MiB per worker']):.0f} MiB per worker",
            "goal": "all written",
            "status": status(complete),
        },
    ]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes (CI)")
    parser.add_argument("--json", type=Path, default=DEFAULT_JSON, help="where to write the results")
    args = parser.parse_args(argv)
    count, big_count, big_keys = (20, 4, 200) if args.quick else (200, 20, 2000)
    repeats = 1 if args.quick else REPEATS
    load_before = os.getloadavg()[0]  # other jobs on the machine: 2 workers need 2 idle cores
    scratch = Path(tempfile.mkdtemp(prefix="affmotion-bench-batch-"))
    try:
        files = make_files(scratch / "paper", count, 6)
        rows = throughput(files, scratch, repeats)
        print(table(f"1. Throughput: {count} paper-size files (6 keyframes, 3D)", rows), "\n", flush=True)
        big = large(make_files(scratch / "big", big_count, big_keys), scratch)
        big[0]["keyframes / file"] = big_keys
        print(table(f"2. Large: {big_count} files of {big_keys} keyframes", big), "\n", flush=True)
        goals = targets(rows, big, args.quick)
        print(table("Targets", goals))
        print(f"\nload average (1 min) of the machine: {load_before:.2f} before, {os.getloadavg()[0]:.2f} after")
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    results = {
        "date": date.today().isoformat(),
        "quick": args.quick,
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "platform": platform.platform(),
            "load average (1 min) before, after": [load_before, os.getloadavg()[0]],
        },
        "note": "the machine may be shared with other jobs: timings are noisy, the 2-worker speed-up above all",
        "throughput": rows,
        "large": big,
        "targets": goals,
    }
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=1, allow_nan=False) + "\n")
    print(f"\nresults written to {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
