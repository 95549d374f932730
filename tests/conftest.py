"""Fixtures shared by the tests: a command-line workspace, the benchmark scripts' quick runs."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from affmotion import examples
from affmotion.cli import main
from affmotion.io import Scene, save_keyframes
from benchmark_modules import BENCHMARKS


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    """A folder with fig3's keyframes (with their shape) and its optimised motion: (folder, keys, motion).

    One per test module, so that modules never see each other's files.
    """
    folder = tmp_path_factory.mktemp("cli")
    ex = examples.get("fig3")
    keys = save_keyframes(Scene(ex.keyframes, shape=ex.shape), folder / "fig3.json")
    motion = folder / "fig3-motion.json"
    assert main(["optimize", str(keys), "-o", str(motion), "--quiet"]) == 0
    return folder, keys, motion


@pytest.fixture
def quick_benchmark(tmp_path):
    """Run ``benchmarks/NAME --quick --json FILE`` in a fresh interpreter: (its standard output, the results).

    The script must exit 0 and write strict JSON (a NaN or an infinity in the results fails the test).
    """

    def run(name: str) -> tuple[str, dict]:
        out = tmp_path / f"{Path(name).stem}.json"
        done = subprocess.run(
            [sys.executable, str(BENCHMARKS / name), "--quick", "--json", str(out)],
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
        )
        assert done.returncode == 0, done.stderr
        results = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"{c} in the results"))
        assert results["quick"] is True
        return done.stdout, results

    return run
