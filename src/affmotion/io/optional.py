"""Optional dependencies: import one, or say which ``pip install`` brings it (readers and exporters alike)."""

from __future__ import annotations

import importlib
from types import ModuleType

__all__ = ["require"]


def require(module: str, package: str, extra: str, purpose: str) -> ModuleType:
    """Import an optional dependency, or raise an ImportError naming it and its extra.

    Examples
    --------
    >>> from affmotion.io.optional import require
    >>> require("json", "json", "none", "Reading").__name__
    'json'
    >>> require("no_such_module", "no-such", "x", "This export")
    Traceback (most recent call last):
    ...
    ImportError: This export needs the optional package 'no-such': pip install 'affmotion[x]'
    """
    try:
        return importlib.import_module(module)
    except ImportError as error:
        raise ImportError(
            f"{purpose} needs the optional package {package!r}: pip install 'affmotion[{extra}]'"
        ) from error
