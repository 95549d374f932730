"""The Blender add-on shipped with affmotion (``affmotion blender-addon -o affmotion_blender.zip``).

The add-on (:mod:`affmotion.blender.addon`, installed in Blender as the
package ``affmotion_blender``) imports nothing of affmotion: inside Blender it
runs the ``affmotion`` command on temporary files (Blender's own Python with
``-m affmotion`` where affmotion is installed there, else ``affmotion`` on the
PATH, else the command set in its preferences). What it does is in the
add-on's docstring and the README ("Blender").

Install: ``affmotion blender-addon -o affmotion_blender.zip``, then in Blender
Edit > Preferences > Add-ons > (the menu at the top right) Install from Disk,
pick the zip and tick "affmotion".
"""

from __future__ import annotations

import io
import os
import re
import zipfile
from collections.abc import Iterable
from pathlib import Path

from .._version import __version__
from ..io import write_atomic

__all__ = ["ADDON_PACKAGE", "addon_source", "write_addon"]

ADDON_PACKAGE = "affmotion_blender"  # the add-on's package name inside Blender


def addon_source() -> str:
    """The add-on's ``__init__.py``: :mod:`affmotion.blender.addon` with this affmotion's version in ``bl_info``."""
    text = (Path(__file__).with_name("addon.py")).read_text(encoding="utf-8")
    numbers = tuple(int(n) for n in re.findall(r"\d+", __version__)[:3])
    return text.replace('"version": (0, 0, 0),', f'"version": {numbers!r},', 1)


def write_addon(path: str | os.PathLike, *, inputs: Iterable[str | os.PathLike] = ()) -> Path:
    """Write the add-on as a zip that Blender's "Install from Disk" takes (``affmotion_blender/__init__.py``).

    Parameters
    ----------
    path : path-like
        The zip to write (atomically, never onto one of ``inputs``).
    inputs : iterable of path-like

    Returns
    -------
    Path

    Examples
    --------
    >>> import tempfile, zipfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> zipfile.ZipFile(write_addon(folder / "affmotion_blender.zip")).namelist()
    ['affmotion_blender/__init__.py']
    """
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(f"{ADDON_PACKAGE}/__init__.py", addon_source())
    return write_atomic(path, buffer.getvalue(), inputs=inputs)
