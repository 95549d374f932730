"""Batch runs: one task (optimise, fit) over a whole library of files, on this machine or a Dask cluster.

:func:`run` expands files and globs, skips every input whose output is
complete and was made from the same bytes with the same options, sends the
rest to a ``dask.distributed`` cluster (a :class:`distributed.LocalCluster` of
worker processes with one thread each, BLAS pinned to one thread, unless a
``client`` of an existing cluster is given) and returns a :class:`BatchReport`,
which it also writes as ``batch-report.json`` and ``batch-report.md`` into the
output folder. ``affmotion batch`` is the same on the command line.

Outputs
-------
An input ``DIR/sub/keys.json`` becomes ``OUT/sub/keys.motion.json`` (the
folders below the inputs' common folder are kept). Each output is written
atomically (a temporary file beside it, then a rename), and its ``info``
holds a ``batch`` record: the task, the input's path, the SHA-256 of its bytes
and the task's options. A later run with the same task and options skips the
inputs whose output has that record (resumable after a crash or Ctrl-C);
``force=True`` recomputes.

Failures
--------
A bad input never stops the batch: its entry gets status ``"failed"`` and the
one line ``affmotion optimize`` would print for it (``affmotion: error: …``).
An input on which Newton's method did not converge in its budget gets status
``"unconverged"``: its motion is written (it meets the keyframes; its file says
``converged: false``) and the error column holds the command's warning line.
Both make the command exit with 1. Each input runs in a process apart from
its worker (:class:`Sandbox`): an input whose reader crashes (a segmentation
fault in a C library) or that runs past ``timeout`` seconds fails alone, its
error naming the signal or the time, and the worker goes on with its other
files. Inputs in the output folder named like its outputs are left out
(``BatchReport.left_out``);
an output that a batch did not write (the user's own file) is never
overwritten: that input fails. Two batches into one folder merge their
reports. A worker process that dies (killed, out of
memory) costs a rerun of its tasks on another worker, not a result: the Dask
scheduler reschedules them by itself, up to ``retries`` + 1 attempts for a
local cluster (Dask's ``distributed.scheduler.allowed-failures``; an existing
cluster keeps its own setting), and an exception escaping a task (not one of
the input's: those are caught and reported) is retried by Dask's own
``retries=`` of ``Client.submit``.

Files go to Dask in chunks (:func:`chunk_size`: about 8 tasks per worker
thread, at most 16 files each), so that Dask's cost of a task, a few
milliseconds, is spread over files that take milliseconds themselves; a chunk
rerun after its worker died redoes only the files it had not written.

Tasks
-----
``TASKS`` maps a name to a :class:`Task`. ``optimize`` takes exactly the
options of ``affmotion optimize`` (:class:`affmotion.tasks.OptimizeOptions`)
and runs the same code (:func:`affmotion.tasks.run_optimize`); ``fit`` takes
those of ``affmotion fit`` (:class:`affmotion.tasks.FitOptions`) and runs
:func:`affmotion.tasks.run_fit` on marker (.c3d, .csv) and BVH files.

Modules
-------
``report`` (the entries and the report files), ``task`` (the kinds of work),
``paths`` (inputs and outputs), ``resume`` (what an earlier run left),
``work`` (what a worker does), ``sandbox`` (the process apart each input runs in), ``cluster`` (Dask), ``runner`` (:func:`run`),
``progress`` (the display of ``affmotion batch``).
"""

from __future__ import annotations

from .cluster import INSTALL_HINT, WORKER_ENVIRONMENT, connect, local_client
from .paths import expand_inputs, output_paths
from .progress import Progress
from .report import REPORT_FORMAT, REPORT_JSON, REPORT_MARKDOWN, REPORT_VERSION, STATUSES, BatchEntry, BatchReport
from .resume import file_sha256
from .runner import DEFAULT_TIMEOUT, chunk_size, run
from .sandbox import Sandbox
from .task import TASKS, Task
from .work import process_files, process_one

__all__ = [
    "DEFAULT_TIMEOUT",
    "INSTALL_HINT",
    "REPORT_FORMAT",
    "REPORT_JSON",
    "REPORT_MARKDOWN",
    "REPORT_VERSION",
    "STATUSES",
    "TASKS",
    "WORKER_ENVIRONMENT",
    "BatchEntry",
    "BatchReport",
    "Progress",
    "Sandbox",
    "Task",
    "chunk_size",
    "connect",
    "expand_inputs",
    "file_sha256",
    "local_client",
    "output_paths",
    "process_files",
    "process_one",
    "run",
]
