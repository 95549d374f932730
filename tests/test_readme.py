"""The README's Python example runs as written and prints what the README says."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)


def test_readme_has_a_python_example():
    assert _python_blocks(), "the README should show a Python example"


@pytest.mark.parametrize("index", range(len(_python_blocks())))
def test_readme_example_runs(index, capsys):
    exec(compile(_python_blocks()[index], f"README block {index}", "exec"), {})
    printed = capsys.readouterr().out
    text = README.read_text(encoding="utf-8")
    # The R* values the README quotes for the example are the ones it prints.
    values = [float(v) for v in re.findall(r"R\* =\s+([\d.]+)", printed)]
    quoted = [float(v) for v in re.findall(r"then ([\d.]+), ([\d.]+), ([\d.]+) after", text)[0]]
    assert [round(v, 2) for v in values[1:]] == quoted


def test_readme_keyframe_format_example_loads(tmp_path):
    from affmotion.io import load_scene

    block = re.findall(r"```json\n(.*?)```", README.read_text(encoding="utf-8"), re.S)[0]
    path = tmp_path / "keys.json"
    path.write_text(block)
    scene = load_scene(path)
    assert len(scene.keyframes) == 3 and scene.keyframes.dim == 2
    assert scene.shape is not None and scene.masses.tolist() == [1.0]
