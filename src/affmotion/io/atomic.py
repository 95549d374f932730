"""Atomic writes: a file is written whole or not at all, and never onto a file the user named as input.

Every writer of affmotion goes through :func:`write_atomic_with`: a temporary
file in the same folder, then a rename, and never onto a file the user named
as input. The temporary's name carries the writing machine's name and the
writing process's id (``.out.json.affmotion-node1-4242-k3j2h1ab.tmp.json``),
so that a later write into the folder recognises and removes those of
processes of this machine that died (killed mid-write) while it leaves those
of running ones alone — and those of every other machine, whose processes it
cannot see (a folder shared by the workers of a cluster).

An interrupt (Ctrl-C) that a library swallowed still stops the writes: the
command line's handler of SIGINT calls :func:`note_interrupt`, and from then
on no write is committed (:func:`write_atomic_with` raises KeyboardInterrupt
and removes its temporary). usd-core's import catches a KeyboardInterrupt
raised inside it, so an export interrupted there would otherwise finish.
"""

from __future__ import annotations

import contextlib
import os
import re
import socket
import tempfile
import threading
from collections.abc import Callable, Iterable
from pathlib import Path

from ..errors import InputError

__all__ = [
    "check_not_input",
    "clear_interrupt",
    "note_interrupt",
    "remove_stale_temporaries",
    "temporary_host",
    "write_atomic",
    "write_atomic_with",
]

# What marks a temporary of write_atomic_with: ".{name}.affmotion-{host}-{pid}-{8 random}.tmp{suffix}".
_TEMPORARY_MARK = "affmotion"
_TEMPORARY = re.compile(
    rf"\..+\.{_TEMPORARY_MARK}-(?P<host>[A-Za-z0-9_-]+)-(?P<pid>[0-9]+)-[a-z0-9_]{{8}}\.tmp(\.[^.]*)?"
)
_INTERRUPTED = threading.Event()


def temporary_host() -> str:
    """This machine's name as temporaries carry it: the host name's first label, letters, digits, - and _ only.

    Examples
    --------
    >>> from affmotion.io.atomic import temporary_host
    >>> import re
    >>> bool(re.fullmatch(r"[A-Za-z0-9_-]{1,63}", temporary_host()))
    True
    """
    name = socket.gethostname().split(".")[0]
    return re.sub(r"[^A-Za-z0-9_-]", "_", name)[:63] or "host"


def note_interrupt() -> None:
    """Commit no write from now on (the command line calls it on SIGINT): see the module's docstring."""
    _INTERRUPTED.set()


def clear_interrupt() -> None:
    """Commit writes again (a command line run in-process begins with it)."""
    _INTERRUPTED.clear()


def _stop_if_interrupted() -> None:
    if _INTERRUPTED.is_set():
        raise KeyboardInterrupt


def write_atomic_with(
    path: str | os.PathLike, write: Callable[[str], None], *, inputs: Iterable[str | os.PathLike] = ()
) -> Path:
    """Let ``write(temporary)`` make a file beside ``path``, then rename it onto ``path``.

    The temporary file ends in ``path``'s suffix, so libraries that choose a
    format by the name (matplotlib, USD, glTF) see the right one. An existing
    target keeps its permissions; a new one gets those of a plain ``open``.
    Nothing is left behind when ``write`` fails, and an old target is untouched.

    Parameters
    ----------
    path : path-like
    write : callable
        Called with the temporary file's name; must write the whole file.
    inputs : iterable of path-like
        Files the user gave as input; writing onto one of them is refused.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        When ``path`` is one of ``inputs``.
    FileNotFoundError
        When the folder does not exist.
    """
    target = Path(path)
    check_not_input(target, inputs)
    folder = target.parent
    if not folder.is_dir():
        raise FileNotFoundError(f"Cannot write {str(target)!r}: the folder {str(folder)!r} does not exist.")
    _stop_if_interrupted()
    remove_stale_temporaries(folder)
    handle, temporary = tempfile.mkstemp(
        dir=folder,
        prefix=f".{target.name}.{_TEMPORARY_MARK}-{temporary_host()}-{os.getpid()}-",
        suffix=f".tmp{target.suffix.lower()}",
    )
    try:
        os.close(handle)
        write(temporary)
        _stop_if_interrupted()  # an interrupt swallowed during the write: the file is not committed
        if target.exists():
            mode = target.stat().st_mode & 0o777
        else:
            umask = os.umask(0)
            os.umask(umask)
            mode = 0o666 & ~umask
        os.chmod(temporary, mode)  # mkstemp made it private (0600)
        os.replace(temporary, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(temporary)
        raise
    return target


def _process_alive(pid: int) -> bool:
    """Whether a process of this id runs (on this machine); True when unsure, so nothing live is removed."""
    if pid <= 0:
        return True
    try:
        os.kill(pid, 0)  # signal 0: only asks whether the process exists
    except ProcessLookupError:
        return False
    except (PermissionError, OSError, OverflowError):
        return True  # it exists under another user, or the question cannot be asked
    return True


def remove_stale_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporaries that writers of processes no longer running on this machine left in ``folder``.

    :func:`write_atomic_with` removes its temporary on every failure it sees,
    but a process killed outright (SIGKILL, a power cut) cannot; its
    temporary's name carries its machine's name and its process id, by which
    a later write recognises it. Temporaries of running processes — a
    concurrent write — are left alone, and so are those of other machines
    (whose processes cannot be seen from here; a process id of theirs may be
    free here) and every file not named like a temporary of this version
    (older ones named no machine: they stay too).

    Parameters
    ----------
    folder : path-like

    Returns
    -------
    list of Path
        The files removed.
    """
    removed, host = [], temporary_host()
    with contextlib.suppress(OSError), os.scandir(folder) as entries:
        for entry in entries:
            match = _TEMPORARY.fullmatch(entry.name)
            if match is None or match["host"] != host or _process_alive(int(match["pid"])):
                continue
            with contextlib.suppress(OSError):  # gone already, or not ours to remove
                if entry.is_file(follow_symlinks=False):
                    os.unlink(entry.path)
                    removed.append(Path(entry.path))
    return removed


def write_atomic(path: str | os.PathLike, data: str | bytes, *, inputs: Iterable[str | os.PathLike] = ()) -> Path:
    """Write text or bytes atomically, refusing to replace an input (see :func:`write_atomic_with`).

    Parameters
    ----------
    path : path-like
    data : str or bytes
    inputs : iterable of path-like
        Files the user gave as input; writing onto one of them is refused.

    Returns
    -------
    Path
    """
    payload = data.encode("utf-8") if isinstance(data, str) else data

    def write(temporary: str) -> None:
        with open(temporary, "wb") as stream:
            stream.write(payload)

    return write_atomic_with(path, write, inputs=inputs)


def check_not_input(path: str | os.PathLike, inputs: Iterable[str | os.PathLike]) -> None:
    """Raise InputError when ``path`` names the same file as one of ``inputs``."""
    target = Path(path).resolve()
    for given in inputs:
        if Path(given).resolve() == target:
            raise InputError(f"Refusing to write {path}: it is an input file; choose another output name.")
