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


def _command_list() -> list[str]:
    """The lines of the README's command list (the first sh block of "The command line")."""
    section = README.read_text(encoding="utf-8").split("## The command line", 1)[1]
    block = re.search(r"```sh\n(.*?)```", section, re.S)[1]
    return [line for line in block.splitlines() if line.strip()]


def test_the_readme_command_list_runs_top_to_bottom_as_written(tmp_path, monkeypatch, capsys):
    # Before: line 10 (`convert frames.csv -o keys.json`) overwrote the keyframes the lines below read.
    import shlex

    import matplotlib

    from affmotion.cli import build_parser, main

    pytest.importorskip("distributed")
    pytest.importorskip("rhino3dm")
    pytest.importorskip("pygltflib")
    ezc3d = pytest.importorskip("ezc3d")
    from test_mocap import LABELS, cluster, write_c3d

    matplotlib.use("Agg")
    monkeypatch.chdir(tmp_path)
    # What the list reads besides its own outputs: a recording and a library of keyframe files.
    assert ezc3d and {"RASI", "LASI", "RPSI", "LPSI"} <= set(LABELS)
    write_c3d(tmp_path / "trial.c3d", cluster(200)[1])
    (tmp_path / "library").mkdir()
    for name in ("fig2", "fig3"):
        assert main(["examples", name, "-o", f"library/{name}.json", "-q"]) == 0
    lines = _command_list()
    assert lines[0].startswith("affmotion examples fig3 -o keys.json")
    for line in lines:
        words = shlex.split(line, comments=True)
        assert words[0] == "affmotion", line
        if words[1] == "edit":  # a server until Ctrl-C: parsed, not served
            build_parser().parse_args(words[1:])
            continue
        keys = (tmp_path / "keys.json").read_bytes() if (tmp_path / "keys.json").exists() else None
        code = main(words[1:])
        assert code == 0, f"{line}: {capsys.readouterr().err}"
        if keys is not None:
            assert (tmp_path / "keys.json").read_bytes() == keys, f"{line} changed keys.json"
    capsys.readouterr()
    for made in ("motion.json", "frames.json", "rigid.json", "pelvis.json", "sweep.3dm", "motion.glb"):
        assert (tmp_path / made).is_file(), made
    assert (tmp_path / "motions" / "fig3.motion.json").is_file()
    assert (tmp_path / "affmotion-demo" / "summary.md").is_file()
