"""Each input of a batch in a process apart from its worker: a crash or a hang costs that input only.

A reader in C or C++ (ezc3d for C3D files) can crash its process on a
malformed file (a segmentation fault), and a parser can stall; inside a Dask
worker either would take the worker's other files with it (a crash: the
chunk is rerun elsewhere until Dask gives up on all of it, ``KilledWorker``; a
hang: the batch waits for ever). So a worker runs its files in a
:class:`Sandbox`, a child process of its own that does them one at a time
(:func:`affmotion.batch.process_one`: read, compute, write) and that the
worker replaces when it dies or when a file runs past its time (it is
killed): that file is reported failed with the reason, the next one goes to a
fresh sandbox. A sandbox lives as long as its worker thread, so its imports
and compiled kernels serve every file after the first; a file costs a round
trip through a pipe besides (well under a millisecond).

The child runs :func:`serve`; it talks on a pipe of its
own (what the task prints goes to standard error), and it ends when its
worker does. ``AFFMOTION_SANDBOX_IMPORT`` names a module each child imports
before its first file: the tests make a reader crash or hang with it.
"""

from __future__ import annotations

import contextlib
import importlib
import os
import pickle
import select
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, BinaryIO

__all__ = ["Sandbox", "sandbox_for_thread", "serve"]

_LENGTH = struct.Struct(">Q")
_WORK = "affmotion.batch.work:process_one"  # by name: the child imports it (no import cycle with work)
_READY = "ready"
# Seconds a new sandbox may take to import affmotion before its file fails (a loaded machine: a few seconds).
_START_TIMEOUT = 300.0
_PARENT_POLL = 1.0  # seconds between the child's checks that its worker still runs
_CHILD = "import sys; from affmotion.batch.sandbox import serve; serve(int(sys.argv[1]))"


class _Died(Exception):
    """The sandbox's process ended (or closed its pipe) before it answered."""


class Sandbox:
    """A child process that runs :func:`affmotion.batch.process_one` on one input at a time.

    Examples
    --------
    >>> from affmotion.batch.sandbox import Sandbox
    >>> with Sandbox() as sandbox:
    ...     entry = sandbox.run("optimize", "no-such-keys.json", "out.motion.json", None, timeout=300)
    >>> entry["status"], entry["error"]
    ('failed', "affmotion: error: [Errno 2] No such file or directory: 'no-such-keys.json'")
    """

    def __init__(self) -> None:
        self.process: subprocess.Popen[bytes] | None = None

    def __enter__(self) -> Sandbox:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def run(self, task: str, path: str, output: str, options: Any, *, timeout: float | None) -> dict[str, Any]:
        """``process_one(task, path, output, options)`` in the sandbox: its entry, or a failed one.

        ``timeout``: seconds the file may take (None: no limit); past it the
        sandbox is killed and the entry says so. A sandbox that dies while on
        the file (a crash: a signal, or an exit) gives an entry naming how.
        """
        start = time.perf_counter()
        try:
            process = self._started()
        except _Died as died:
            return _failed(path, f"its process could not start ({died})", start)
        try:
            _send(process.stdin, (_WORK, (task, path, output, options)))
            return _receive(process.stdout, timeout)
        except TimeoutError:
            self.close(kill=True)
            return _failed(path, f"took longer than {timeout:g} s (--timeout); stopped", start)
        except (_Died, OSError):
            code = self.close(kill=True)
            return _failed(
                path, f"its process died {_death(code)} while on it; the other inputs are not affected", start
            )

    def _started(self) -> subprocess.Popen[bytes]:
        """The running child, started (and waited for) if there is none."""
        if self.process is not None and self.process.poll() is None:
            return self.process
        self.close()
        root = str(Path(__file__).resolve().parents[2])  # the affmotion this worker runs, for the child too
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [root, os.environ.get("PYTHONPATH")]))}
        self.process = subprocess.Popen(
            [sys.executable, "-c", _CHILD, str(os.getpid())],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
            # Its own session: a Ctrl-C at the terminal interrupts the batch, which stops its sandboxes itself.
            start_new_session=True,
        )
        try:
            if _receive(self.process.stdout, _START_TIMEOUT) != _READY:
                raise _Died("it did not greet")
        except (TimeoutError, OSError) as error:
            self.close(kill=True)
            raise _Died(str(error) or type(error).__name__) from None
        except _Died:
            self.close(kill=True)
            raise
        return self.process

    def close(self, kill: bool = False) -> int | None:
        """End the child (kill it: ``kill``, else close its pipe and wait); its exit code (None: none ran)."""
        process, self.process = self.process, None
        if process is None:
            return None
        with contextlib.suppress(OSError):
            if kill:
                process.kill()
            process.stdin.close()
        try:
            code = process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            code = process.wait()
        process.stdout.close()
        return code


def _failed(path: str, why: str, start: float) -> dict[str, Any]:
    seconds = time.perf_counter() - start
    line = f"affmotion: computation failed: {path}: {why}"
    return {"output": None, "error": line, "worker": None, "status": "failed", "seconds": seconds}


def _death(code: int | None) -> str:
    """How a process ended, as a sentence says it: ``of SIGSEGV``, ``with exit code 3``."""
    if code is not None and code < 0:
        with contextlib.suppress(ValueError):
            return f"of {signal.Signals(-code).name}"
        return f"of signal {-code}"
    return f"with exit code {code}"


def _send(stream: BinaryIO | None, message: Any) -> None:
    data = pickle.dumps(message, protocol=pickle.HIGHEST_PROTOCOL)
    assert stream is not None
    stream.write(_LENGTH.pack(len(data)) + data)
    stream.flush()


def _read_exactly(stream: BinaryIO | None, size: int, deadline: float | None) -> bytes:
    assert stream is not None
    fd, chunks, left = stream.fileno(), [], size
    while left:
        wait = None if deadline is None else max(deadline - time.monotonic(), 0.0)
        if not select.select([fd], [], [], wait)[0]:
            raise TimeoutError
        chunk = os.read(fd, min(left, 1 << 20))
        if not chunk:
            raise _Died("end of its pipe")
        chunks.append(chunk)
        left -= len(chunk)
    return b"".join(chunks)


def _receive(stream: BinaryIO | None, timeout: float | None) -> Any:
    deadline = None if timeout is None else time.monotonic() + timeout
    (size,) = _LENGTH.unpack(_read_exactly(stream, _LENGTH.size, deadline))
    return pickle.loads(_read_exactly(stream, size, deadline))


_LOCAL = threading.local()


def sandbox_for_thread() -> Sandbox:
    """This thread's sandbox (a Dask worker thread keeps one for all its files)."""
    sandbox = getattr(_LOCAL, "sandbox", None)
    if sandbox is None:
        sandbox = _LOCAL.sandbox = Sandbox()
    return sandbox


def _watch_parent(parent: int) -> None:
    """End this process when its worker is gone (killed: nobody would close the pipe)."""
    while True:
        time.sleep(_PARENT_POLL)
        if os.getppid() != parent:
            os._exit(1)


def serve(parent: int) -> None:
    """The child's loop: answer each request of the worker ``parent`` until it closes the pipe.

    Requests come on standard input, answers go out on what was standard
    output; standard output itself then goes to standard error, so that what
    the task prints cannot garble them. SIGINT is ignored: on Ctrl-C the batch
    stops its sandboxes itself.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    channel = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)  # what the task prints goes to standard error, not into the protocol
    requests = sys.stdin.buffer
    threading.Thread(target=_watch_parent, args=(parent,), daemon=True).start()
    hook = os.environ.get("AFFMOTION_SANDBOX_IMPORT")
    if hook:
        importlib.import_module(hook)
    module, _, name = _WORK.partition(":")
    work = getattr(importlib.import_module(module), name)
    _send(channel, _READY)
    while True:
        try:
            request, args = _receive(requests, None)
        except _Died:
            return  # the worker closed the pipe: done
        if request != _WORK:
            raise SystemExit(f"affmotion sandbox: unknown request {request!r}")
        _send(channel, work(*args))
