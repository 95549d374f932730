"""Fixtures shared by the command-line tests."""

import pytest

from affmotion import examples
from affmotion.cli import main
from affmotion.io import Scene, save_keyframes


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
