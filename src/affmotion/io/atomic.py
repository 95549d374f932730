"""Atomic writes: a file is written whole or not at all, and never onto a file the user named as input.

Every writer of affmotion goes through :func:`write_atomic_with`: a temporary
file in the same folder, then a rename, and never onto a file the user named
as input. The temporary's name carries the writing process's id
(``.out.json.affmotion-4242-k3j2h1ab.tmp.json``), so that a later write into
the folder recognises and removes those of processes that died (killed
mid-write) while it leaves those of running ones alone.
"""

from __future__ import annotations

import contextlib
import os
import re
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path

from ..errors import InputError

__all__ = ["check_not_input", "remove_stale_temporaries", "write_atomic", "write_atomic_with"]

# What marks a temporary of write_atomic_with: ".{name}.affmotion-{pid}-{8 random}.tmp{suffix}".
_TEMPORARY_MARK = "affmotion"
_TEMPORARY = re.compile(rf"\..+\.{_TEMPORARY_MARK}-(?P<pid>[0-9]+)-[a-z0-9_]{{8}}\.tmp(\.[^.]*)?")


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
    remove_stale_temporaries(folder)
    handle, temporary = tempfile.mkstemp(
        dir=folder, prefix=f".{target.name}.{_TEMPORARY_MARK}-{os.getpid()}-", suffix=f".tmp{target.suffix.lower()}"
    )
    try:
        os.close(handle)
        write(temporary)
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
    """Remove the temporaries that writers of processes no longer running left in ``folder``.

    :func:`write_atomic_with` removes its temporary on every failure it sees,
    but a process killed outright (SIGKILL, a power cut) cannot; its
    temporary's name carries its process id, by which a later write
    recognises it. Temporaries of running processes — a concurrent write —
    are left alone, and so is every file not named like a temporary.

    Parameters
    ----------
    folder : path-like

    Returns
    -------
    list of Path
        The files removed.
    """
    removed = []
    with contextlib.suppress(OSError), os.scandir(folder) as entries:
        for entry in entries:
            match = _TEMPORARY.fullmatch(entry.name)
            if match is None or _process_alive(int(match["pid"])):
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
