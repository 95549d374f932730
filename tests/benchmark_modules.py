"""The benchmark scripts (and their neighbours under benchmarks/) as modules, for the tests that share their data."""

import importlib.util
import sys
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parents[1] / "benchmarks"


def load(name: str):
    """``benchmarks/NAME.py`` as a module, loaded once (so that a script importing its neighbour finds it)."""
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, BENCHMARKS / f"{name}.py")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # bench_rigid imports riemannian_cubic, beside it, by name
        spec.loader.exec_module(module)
    return sys.modules[name]
