"""Imported by every batch sandbox of a test (``AFFMOTION_SANDBOX_IMPORT=sandbox_hooks``): a reader that crashes or hangs.

An input whose name has ``segfault`` in it kills the process reading it with
SIGSEGV, as a C reader's bad memory access does; one with ``hang`` in it
stalls its reader for an hour.
"""

import os
import signal
import sys
import time
from pathlib import Path

from affmotion.batch import task as batch_task

_read = batch_task.load_scene
# Only in a sandbox (``python -c``) asked for it: pytest imports this file too, to look for doctests.
_ACTIVE = os.environ.get("AFFMOTION_SANDBOX_IMPORT") == "sandbox_hooks" and sys.argv[0] == "-c"


def _load_scene(path, **options):
    name = Path(path).name
    if "segfault" in name:
        os.kill(os.getpid(), signal.SIGSEGV)
    if "hang" in name:
        time.sleep(3600)
    return _read(path, **options)


if _ACTIVE:
    batch_task.load_scene = _load_scene
