"""The module paths of affmotion 0.1 that the layered layout moved: still importable, one table.

In 0.1 every module sat in the top folder (``affmotion.pipeline``,
``affmotion.rigidity``, …). They now live in the layer subpackages
(:mod:`affmotion.solve.pipeline`, :mod:`affmotion.objectives.rigidity`, …).
The old path of every moved module still imports — the same module object,
so a monkeypatch or an ``isinstance`` through it behaves alike — through one
import hook installed by ``affmotion/__init__``, the way SciPy kept
``scipy.interpolate.fitpack`` importable after moving it behind the package.

Paths the README documents (:data:`STABLE`) are permanent aliases; the others
warn with a :class:`DeprecationWarning` naming the new path and go in
:data:`REMOVAL`. Names that left a module that still exists
(:data:`MOVED_NAMES`, e.g. ``affmotion.export.export_bundle``, now the demo's)
are served by that module's ``__getattr__`` through :func:`moved_attribute`,
so that the module need not import the floor above it.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from types import ModuleType
from typing import Any

REMOVAL = "0.3.0"
"""The release that drops the deprecated (undocumented) old module paths."""

MOVED: dict[str, str] = {
    "_affine": "_kernel.affine",
    "_banded": "_kernel.banded",
    "_bspline": "_kernel.bspline",
    "_kernels": "_kernel.compiled",
    "_numba_kernels": "_kernel.rigidity_numba",
    "_fit_kernels": "_kernel.influence",
    "_fit_numba": "_kernel.influence_numba",
    "keyframes": "model.keyframes",
    "parameterization": "model.keyframes",
    "motion": "model.motion",
    "rigid": "model.rigid_projection",
    "sweep": "model.sweep",
    "shapes": "model.shapes",
    "auxiliary": "model.auxiliary",
    "_assembly": "objectives.assembly",
    "rigidity": "objectives.rigidity",
    "energy": "objectives.energy",
    "smoothness": "objectives.smoothness",
    "certificate": "objectives.certificate",
    "normalization": "objectives.normalization",
    "interpolation": "solve.interpolation",
    "constraints": "solve.constraints",
    "problem": "solve.problem",
    "optimization": "solve.optimization",
    "pipeline": "solve.pipeline",
    "rigidmode": "solve.rigid_mode",
    "editing": "solve.edit_session",
    "measures": "analysis.measures",
    "baselines": "analysis.baselines",
    "comparison": "analysis.comparison",
    "results": "analysis.reports",
    "mocap": "io.mocap",
    "fit_plotting": "plotting.residuals",
    "display": "plotting.display",
}
"""Old module (under ``affmotion.``) → its module now."""

MOVED_NAMES: dict[str, dict[str, str]] = {"affmotion.export": {"export_bundle": "affmotion.demo"}}
"""Names that moved out of a module that still exists: module → {name: the module that has it now} (deprecated)."""

STABLE = frozenset(
    {"baselines", "measures", "mocap", "comparison", "certificate", "sweep", "smoothness", "rigidmode", "display"}
)
"""Old paths the README documents: kept for good, without a warning."""


def _importer_level() -> int:
    """The warning's stack level of the code that imports: past this module and importlib's own frames."""
    frame, level = sys._getframe(2), 3
    while frame is not None and frame.f_code.co_filename.startswith("<frozen importlib"):
        frame, level = frame.f_back, level + 1
    return level


class _AliasLoader(importlib.abc.Loader):
    def __init__(self, old: str, new: str) -> None:
        self.old, self.new = old, new

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> ModuleType:
        module = importlib.import_module(self.new)
        self.spec = module.__spec__
        return module

    def exec_module(self, module: ModuleType) -> None:
        # Already executed under its own name; importlib has just put the alias's spec on it.
        module.__spec__ = self.spec


class _AliasFinder(importlib.abc.MetaPathFinder):
    """Finds ``affmotion.<old>`` as the module it moved to (:data:`MOVED`)."""

    def find_spec(self, fullname: str, path=None, target=None) -> importlib.machinery.ModuleSpec | None:
        package, _, leaf = fullname.partition(".")
        if package != "affmotion" or leaf not in MOVED:
            return None
        new = f"affmotion.{MOVED[leaf]}"
        if leaf not in STABLE:
            warnings.warn(
                f"{fullname} moved to {new}; the old path goes in affmotion {REMOVAL}.",
                DeprecationWarning,
                stacklevel=_importer_level(),
            )
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(fullname, new))


def moved_attribute(module: str, name: str) -> Any:
    """The module ``__getattr__`` of a module some of whose names moved (:data:`MOVED_NAMES`): the name from
    its new home, with a DeprecationWarning; AttributeError for any other name."""
    target = MOVED_NAMES.get(module, {}).get(name)
    if target is None:
        raise AttributeError(f"module {module!r} has no attribute {name!r}")
    warnings.warn(
        f"{module}.{name} is deprecated and will be removed in the next release; use {target}.{name}.",
        DeprecationWarning,
        stacklevel=3,
    )
    return getattr(importlib.import_module(target), name)


def install() -> None:
    """Put the alias finder on ``sys.meta_path`` (once)."""
    if not any(isinstance(finder, _AliasFinder) for finder in sys.meta_path):
        sys.meta_path.append(_AliasFinder())
