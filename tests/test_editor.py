"""The editor's protocol and server without a browser: messages, refusals, paths, the token, size limits."""

import asyncio
import json
import re
import signal
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import BSpline

from affmotion import InputError, Keyframes, examples
from affmotion.cli import main
from affmotion.editor import Editor
from affmotion.editor.protocol import MAX_KEYFRAMES
from affmotion.io import Scene, load_motion, load_scene, save_keyframes
from editor_helpers import long_keyframes, start_editor

aiohttp = pytest.importorskip("aiohttp")


@pytest.fixture
def workspace(tmp_path, monkeypatch):
    """A working directory with fig3's keyframes in keys.json; returns the folder."""
    ex = examples.get("fig3")
    save_keyframes(Scene(ex.keyframes.with_times("uniform"), shape=ex.shape), tmp_path / "keys.json")
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.fixture
def editor(workspace):
    scene = load_scene(workspace / "keys.json")
    return Editor(scene, source=workspace / "keys.json", knots_per_interval=2)


def matrix_of(editor, i):
    return editor.session.keyframes.matrices[i]


def test_move_reply_and_motion_meet_the_new_keyframe(editor):
    matrix = matrix_of(editor, 1).copy()
    matrix[:2, :2] = matrix[:2, :2] @ np.array([[1.1, 0.2], [0.0, 0.9]])
    matrix[:2, 2] += [0.5, -0.25]
    reply = editor.handle({"type": "move", "index": 1, "matrix": matrix.tolist(), "seq": 3})
    assert reply["type"] == "state" and reply["seq"] == 3 and reply["converged"]
    np.testing.assert_array_equal(np.array(reply["keyframes"][1]), matrix)
    # The first state a page gets is whole: the motion as its B-spline, which the page evaluates.
    assert reply["full"] and reply["degree"] == editor.session.degree
    sent = BSpline(np.array(reply["knots"]), np.array(reply["coefficients"]), reply["degree"])
    t = np.linspace(0, 3, 37)
    np.testing.assert_allclose(sent(t), editor.session.motion(t)[:, :2, :], atol=1e-15)
    np.testing.assert_allclose(editor.session.motion(1.0), matrix, atol=1e-12)
    np.testing.assert_array_equal(reply["test_vectors"], np.eye(2))
    assert reply["ratio"] == pytest.approx(reply["value"] / reply["lower_bound"])
    json.dumps(reply, allow_nan=False)  # what the server sends is strict JSON


@pytest.mark.parametrize(
    ("matrix", "match"),
    [
        ([[float("nan"), 0, 0], [0, 1, 0], [0, 0, 1]], "real number|finite"),
        ([[None, 0, 0], [0, 1, 0], [0, 0, 1]], "real number"),
        ([[1, 2, 0], [0.5, 1, 0], [0, 0, 1]], "singular"),
        ([[1, 0, 0], [0, 1, 0], [1, 0, 1]], "not affine"),
        ([[1, 0], [0, 1]], "shape"),
        ("eye", "array|real number"),
    ],
)
def test_bad_keyframes_are_refused_and_the_session_stays_usable(editor, matrix, match):
    before = editor.session.motion.coefficients.copy()
    reply = editor.handle({"type": "move", "index": 1, "matrix": matrix, "seq": 1})
    assert reply["type"] == "error" and reply["seq"] == 1
    assert re.search(match, reply["message"]), reply["message"]
    np.testing.assert_array_equal(editor.session.motion.coefficients, before)
    assert editor.handle({"type": "move", "index": 1, "matrix": matrix_of(editor, 2).tolist()})["type"] == "state"


@pytest.mark.parametrize(
    ("message", "match"),
    [
        ([1, 2], "JSON object"),
        ({"type": "fly"}, "type"),
        ({"type": "move", "index": 9, "matrix": np.eye(3).tolist()}, "index"),
        ({"type": "move", "index": True, "matrix": np.eye(3).tolist()}, "index"),
        ({"type": "remove", "index": -1}, "index"),
        ({"type": "insert", "t": 7.0}, "strictly inside"),
        ({"type": "configure", "order": 3}, "order"),
        ({"type": "configure", "energy": -1}, "energy"),
        ({"type": "configure", "knots_per_interval": 99}, "knots_per_interval"),
        ({"type": "undo"}, "Nothing to undo"),
        ({"type": "save", "what": "everything", "path": "a.json"}, "what"),
    ],
)
def test_bad_messages_get_an_error_reply(editor, message, match):
    reply = editor.handle(message)
    assert reply["type"] == "error"
    assert re.search(match, reply["message"]), reply["message"]


def test_structural_edits_and_undo(editor):
    assert len(editor.handle({"type": "insert", "t": 0.5})["keyframes"]) == 5
    assert len(editor.handle({"type": "remove", "index": 0})["keyframes"]) == 4
    state = editor.handle({"type": "configure", "order": 1, "energy": 0.5, "knots_per_interval": 1})
    assert (state["order"], state["energy"], state["knots_per_interval"]) == (1, 0.5, 1)
    assert "Energy" in repr(editor.session.objective)
    state = editor.handle({"type": "undo"})
    assert (state["order"], state["energy"], state["knots_per_interval"]) == (2, 0.0, 2)
    assert editor.handle({"type": "redo"})["order"] == 1
    assert editor.handle({"type": "undo"})["can_redo"]


def test_save_writes_loadable_files_only_where_allowed(editor, workspace, tmp_path_factory):
    editor.handle({"type": "move", "index": 2, "matrix": (matrix_of(editor, 2) + np.diag([0.1, 0, 0])).tolist()})
    reply = editor.handle({"type": "save", "what": "motion", "path": "out/motion.json"})
    assert reply["type"] == "error"  # no such folder: the OS says so, the session stays
    (workspace / "out").mkdir()
    reply = editor.handle({"type": "save", "what": "motion", "path": "out/motion.json"})
    assert reply["type"] == "saved", reply
    motion = load_motion(workspace / "out" / "motion.json")
    np.testing.assert_array_equal(motion.coefficients, editor.session.motion.coefficients)
    keys = editor.session.keyframes
    np.testing.assert_allclose(motion(keys.times), keys.matrices, atol=1e-12)
    reply = editor.handle({"type": "save", "what": "keyframes", "path": "edited.json"})
    assert reply["type"] == "saved"
    assert load_scene(workspace / "edited.json").keyframes == keys
    assert load_scene(workspace / "edited.json").shape == editor.shape
    original = (workspace / "keys.json").read_bytes()
    outside = tmp_path_factory.mktemp("elsewhere") / "m.json"
    for path, match in [
        ("keys.json", "input file"),
        (str(workspace / "keys.json"), "input file"),
        ("../escape.json", "below the working directory"),
        (str(outside), "below the working directory"),
        ("out", "folder|ending"),
        ("motion.txt", "ending in .json"),
        ("", "file name"),
    ]:
        reply = editor.handle({"type": "save", "what": "motion", "path": path})
        assert reply["type"] == "error" and re.search(match, reply["message"]), (path, reply)
    assert (workspace / "keys.json").read_bytes() == original
    assert not outside.exists() and not (workspace.parent / "escape.json").exists()
    # The -o file may lie outside the working directory.
    allowed = Editor(load_scene(workspace / "keys.json"), source=workspace / "keys.json", output=outside)
    assert allowed.handle({"type": "save", "what": "motion", "path": str(outside)})["type"] == "saved"
    assert load_motion(outside).dim == 2


def test_export_uses_the_exporters(editor, workspace):
    reply = editor.handle({"type": "export", "path": "sweep.obj"})
    assert reply["type"] == "saved", reply
    assert (workspace / "sweep.obj").read_text().lstrip().startswith(("#", "v", "o", "g", "mtllib"))
    reply = editor.handle({"type": "export", "path": "keys.json"})
    assert reply["type"] == "error"


def test_setup_message(editor):
    setup = editor.setup()
    assert setup["dim"] == 2 and setup["shape"]["polylines"]
    assert setup["paths"] == {
        "keyframes": "keys-edited.json",
        "motion": "motion.json",
        "export": f"motion-{editor.stamp}.glb",
    }


# --- the server, as a subprocess ----------------------------------------------------------------


@pytest.fixture
def server(workspace):
    """`affmotion edit keys.json -o out.json` on a free port; yields (root URL, token, process)."""
    root, token, process = start_editor(workspace, "keys.json", "-o", "out.json")
    try:
        yield root, token, process
    finally:
        process.terminate()
        process.wait(timeout=20)


def status(url):
    try:
        with urllib.request.urlopen(url, timeout=10) as response:
            return response.status, response.read()
    except urllib.error.HTTPError as error:
        return error.code, error.read()


def test_server_needs_the_token_everywhere(server):
    root, token, _ = server
    assert status(f"{root}{token}/")[0] == 200
    assert status(f"{root}{token}/static/editor.js")[0] == 200
    assert status(f"{root}{token}/static/vendor/three/three.module.js")[0] == 200
    wrong = token[:-1] + ("A" if token[-1] != "A" else "B")
    for path in ("", "static/editor.js", "api/motion", "ws", f"{wrong}/", f"x{token}/api/state", "favicon.ico"):
        code, body = status(root + path)
        assert code == 403, path
        assert b"editor.js" not in body and b"coefficients" not in body
    assert status(f"{root}{token}/static/../protocol.py")[0] == 404
    assert status(f"{root}{token}/static/%2e%2e/protocol.py")[0] == 404
    code, body = status(f"{root}{token}/api/motion")
    assert code == 200 and json.loads(body)["dimension"] == 2


def test_websocket_token_origin_nan_and_size_limit(server):
    root, token, _ = server

    async def talk():
        async with aiohttp.ClientSession() as client:
            ws_url = root.replace("http", "ws") + token + "/ws"
            with pytest.raises(aiohttp.WSServerHandshakeError) as refused:
                await client.ws_connect(root.replace("http", "ws") + "ws")
            assert refused.value.status == 403
            with pytest.raises(aiohttp.WSServerHandshakeError) as foreign:
                await client.ws_connect(ws_url, origin="http://evil.example")
            assert foreign.value.status == 403
            async with client.ws_connect(ws_url) as ws:
                assert (await ws.receive_json())["type"] == "setup"
                state = await ws.receive_json()
                assert state["type"] == "state"
                # A NaN keyframe (Python's json writes NaN for it) is refused with a message.
                matrix = np.array(state["keyframes"][1])
                matrix[0, 0] = np.nan
                await ws.send_str(json.dumps({"type": "move", "index": 1, "matrix": matrix.tolist(), "seq": 5}))
                reply = await ws.receive_json()
                assert reply["type"] == "error" and reply["seq"] == 5 and "finite" in reply["message"]
                await ws.send_str("{not json")
                assert (await ws.receive_json())["type"] == "error"
                # Still usable.
                matrix[0, 0] = 1.3
                await ws.send_json({"type": "move", "index": 1, "matrix": matrix.tolist(), "seq": 6})
                reply = await ws.receive_json()
                assert reply["type"] == "state" and reply["converged"]
                # Too large a message: the server closes the connection.
                await ws.send_str(json.dumps({"type": "state", "padding": "x" * 400_000}))
                closing = await ws.receive()
                assert closing.type in (aiohttp.WSMsgType.CLOSE, aiohttp.WSMsgType.CLOSED, aiohttp.WSMsgType.CLOSING)
            # The server goes on serving.
            async with client.ws_connect(ws_url) as ws:
                assert (await ws.receive_json())["type"] == "setup"

    asyncio.run(talk())
    _, body = status(f"{root}{token}/api/keyframes")
    assert json.loads(body)["matrices"][1][0][0] == 1.3


def test_cli_refuses_bad_arguments(workspace, capsys):
    assert main(["edit", "missing.json", "--no-browser"]) == 2
    assert "missing.json" in capsys.readouterr().err
    assert main(["edit", "keys.json", "-o", "keys.json", "--no-browser"]) == 2
    assert "input" in capsys.readouterr().err
    assert main(["edit", "keys.json", "-o", "motion.txt", "--no-browser"]) == 2
    assert ".json" in capsys.readouterr().err
    assert main(["edit", "keys.json", "--port", "70000", "--no-browser"]) == 2
    assert "--port" in capsys.readouterr().err
    assert main(["edit", "keys.json", "--knots-per-interval", "99", "--no-browser"]) == 2
    assert "--knots-per-interval" in capsys.readouterr().err  # the option as typed
    assert Path("keys.json").exists()


def test_ctrl_c_stops_the_server_with_exit_code_130(workspace):
    root, token, process = start_editor(workspace, "keys.json")
    try:
        assert status(f"{root}{token}/")[0] == 200
        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=20)
    finally:
        if process.poll() is None:
            process.kill()
    assert process.returncode == 130
    assert "affmotion: interrupted" in err
    assert (workspace / "keys.json").exists() and not (workspace / "motion.json").exists()


# --- many keyframes, bad messages, nothing lost ------------------------------------------------------


@pytest.fixture(scope="module")
def long_editor(tmp_path_factory):
    """An editor on 150 keyframes (one knot per interval): moves re-optimise a window, then settle."""
    folder = tmp_path_factory.mktemp("long")
    return Editor(Scene(long_keyframes(150)), root=folder, knots_per_interval=1, recovery=folder / "r.json")


def apply_update(page, reply):
    """What the page does with a state: the whole one replaces, a partial one patches (returns the new one)."""
    if reply["full"]:
        return {"keyframes": np.array(reply["keyframes"]), "coefficients": np.array(reply["coefficients"])}
    keyframes, coefficients = page["keyframes"].copy(), page["coefficients"].copy()
    for index, matrix in reply["changed"].items():
        keyframes[int(index)] = matrix
    patch = reply["patch"]
    if patch["coefficients"]:
        coefficients[patch["first"] : patch["first"] + len(patch["coefficients"])] = patch["coefficients"]
    return {"keyframes": keyframes, "coefficients": coefficients}


def test_a_move_on_many_keyframes_sends_a_window_then_the_settled_motion(long_editor):
    editor = long_editor
    page = apply_update(None, editor.state())
    matrix = matrix_of(editor, 70).copy()
    matrix[:2, 2] += [0.4, -0.3]
    reply = editor.handle({"type": "move", "index": 70, "matrix": matrix.tolist(), "seq": 1})
    assert reply["type"] == "state" and not reply["full"] and not reply["settled"]
    assert list(reply["changed"]) == ["70"] and reply["lower_bound"] is None
    # Only a window of control points: 8 keyframe intervals each side, 2 spans each, of about 300.
    assert 0 < len(reply["patch"]["coefficients"]) <= 40
    page = apply_update(page, reply)
    np.testing.assert_array_equal(page["coefficients"], editor.session.motion.coefficients)
    np.testing.assert_array_equal(page["keyframes"], editor.session.keyframes.matrices)
    assert editor.settle()
    reply = editor.update()
    assert reply["settled"] and reply["converged"] and reply["lower_bound"] > 0
    page = apply_update(page, reply)
    np.testing.assert_array_equal(page["coefficients"], editor.session.motion.coefficients)
    assert reply["changed"] == {}
    assert editor.unsaved
    written = editor.autosave()
    assert load_scene(written).keyframes == editor.session.keyframes


BAD_MESSAGES = [
    (None, "got null"),
    ([], "got array"),
    ("move", "got string"),
    (7, "got number"),
    ({}, "type"),
    ({"type": None}, "type"),
    ({"type": "fly"}, "type"),
    ({"type": "move", "index": "1", "matrix": np.eye(3).tolist()}, "index"),
    ({"type": "move", "index": 1.0, "matrix": np.eye(3).tolist()}, "index"),
    ({"type": "move", "index": True, "matrix": np.eye(3).tolist()}, "index"),
    ({"type": "move", "index": 1, "matrix": "eye"}, "matrix"),
    ({"type": "move", "index": 1, "matrix": [[1, 0], [0, 1]]}, "shape"),
    ({"type": "move", "index": 1, "matrix": [[1, 0, "x"], [0, 1, 0], [0, 0, 1]]}, "matrix"),
    ({"type": "move", "index": 1, "matrix": [[1e200, 0, 0], [0, 1e200, 0], [0, 0, 1]]}, "size"),
    ({"type": "move", "index": 1, "matrix": [[1, 0, 1e200], [0, 1, 0], [0, 0, 1]]}, "size"),
    ({"type": "move", "index": 1, "matrix": [[1e308, 0, 0], [0, 1e308, 0], [0, 0, 1]]}, "magnitude"),
    ({"type": "move", "index": 1, "matrix": [[1, 0, 1e308], [0, 1, -1e308], [0, 0, 1]]}, "magnitude"),
    ({"type": "move", "index": 1, "matrix": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "drag": "yes"}, "drag"),
    ({"type": "move", "indices": [1, 1], "matrices": [np.eye(3).tolist()] * 2}, "at most once"),
    ({"type": "move", "indices": [1], "matrices": []}, "same length"),
    ({"type": "retime", "index": 1, "t": 5.0}, "between"),
    ({"type": "retime", "index": 1, "t": "soon"}, "t"),
    ({"type": "insert", "t": [1]}, "t"),
    ({"type": "configure", "order": "2"}, "order"),
    ({"type": "save", "what": "motion", "path": 5}, "path"),
    ({"type": "move", "index": 1, "matrix": np.eye(3).tolist(), "deep": json.loads("[" * 20 + "]" * 20)}, "deep"),
]


@pytest.mark.parametrize("message, match", BAD_MESSAGES)
def test_every_bad_message_gets_an_error_and_changes_nothing(editor, message, match):
    session = editor.session
    before = (session.keyframes, session.motion, session.can_undo)
    reply = editor.handle(message)
    assert reply["type"] == "error", reply
    assert re.search(match, reply["message"]), reply["message"]
    assert (session.keyframes, session.motion, session.can_undo) == before
    json.dumps(reply, allow_nan=False)
    # Still usable afterwards.
    matrix = matrix_of(editor, 2).copy()
    matrix[:2, 2] += 0.1
    assert editor.handle({"type": "move", "index": 2, "matrix": matrix.tolist()})["type"] == "state"


def test_an_unforeseen_failure_is_an_error_reply_too(editor, monkeypatch, capsys):
    def broken(*args, **kwargs):
        raise np.linalg.LinAlgError("Matrix is not positive definite")

    monkeypatch.setattr(editor.session, "move", broken)
    before = editor.session.motion
    reply = editor.handle({"type": "move", "index": 1, "matrix": matrix_of(editor, 1).tolist(), "seq": 4})
    assert reply == {"type": "error", "message": reply["message"], "seq": 4}
    assert "LinAlgError" in reply["message"] and "nothing changed" in reply["message"]
    assert editor.session.motion is before
    assert "LinAlgError" in capsys.readouterr().err


def test_retime_moves_a_keyframe_in_time_and_a_drag_is_one_undo_step(editor):
    times = editor.session.keyframes.times.copy()
    for t, drag in ((1.2, False), (1.3, True), (1.4, True)):
        reply = editor.handle({"type": "retime", "index": 1, "t": t, "drag": drag})
        assert reply["type"] == "state" and reply["full"] and reply["times"][1] == t
    np.testing.assert_allclose(editor.session.motion(1.4), matrix_of(editor, 1), atol=1e-12)
    editor.handle({"type": "undo"})
    np.testing.assert_array_equal(editor.session.keyframes.times, times)


def test_several_keyframes_move_together(editor):
    editor.state()  # what the page has: the next state tells what changed
    matrices = [matrix_of(editor, i).copy() for i in (1, 2)]
    for m in matrices:
        m[:2, 2] += [0.3, 0.2]
    reply = editor.handle({"type": "move", "indices": [1, 2], "matrices": [m.tolist() for m in matrices]})
    assert reply["type"] == "state" and sorted(reply["changed"]) == ["1", "2"]
    np.testing.assert_allclose(editor.session.motion([1.0, 2.0]), matrices, atol=1e-12)
    editor.handle({"type": "undo"})
    assert not editor.session.can_undo


def test_existing_files_are_replaced_only_after_a_confirmation(editor, workspace):
    (workspace / "mine.glb").write_bytes(b"precious")
    reply = editor.handle({"type": "export", "path": "mine.glb", "seq": 2})
    assert reply["type"] == "confirm" and "exists" in reply["message"] and reply["seq"] == 2
    assert (workspace / "mine.glb").read_bytes() == b"precious"
    assert reply["request"] == {"type": "export", "path": "mine.glb", "overwrite": True}
    assert editor.handle(reply["request"])["type"] == "saved"
    assert (workspace / "mine.glb").read_bytes()[:4] == b"glTF"
    # A file this session wrote is replaced without asking again; a save asks as an export does.
    assert editor.handle({"type": "export", "path": "mine.glb"})["type"] == "saved"
    (workspace / "other.json").write_text("{}")
    assert editor.handle({"type": "save", "what": "motion", "path": "other.json"})["type"] == "confirm"
    assert (workspace / "other.json").read_text() == "{}"


def test_default_export_names_differ_between_sessions(workspace):
    scene = load_scene(workspace / "keys.json")
    first = Editor(scene, knots_per_interval=1)
    first.stamp = "20261221-101500"
    second = Editor(scene, knots_per_interval=1)
    assert first.default_paths()["export"] == "motion-20261221-101500.glb"
    assert second.default_paths()["export"] != first.default_paths()["export"]
    assert re.fullmatch(r"motion-\d{8}-\d{6}\.glb", second.default_paths()["export"])


def test_unsaved_autosave_and_discard(workspace):
    recovery = workspace / "keys.recovery.json"
    editor = Editor(load_scene(workspace / "keys.json"), knots_per_interval=1, recovery=recovery)
    assert not editor.unsaved and editor.autosave() is None and not recovery.exists()
    matrix = matrix_of(editor, 1).copy()
    matrix[:2, 2] += 0.5
    assert editor.handle({"type": "move", "index": 1, "matrix": matrix.tolist()})["unsaved"]
    assert editor.autosave() == recovery
    np.testing.assert_array_equal(load_scene(recovery).keyframes.matrices[1], matrix)
    editor.discard_recovery()
    assert recovery.exists()  # not while there are unsaved edits
    assert editor.handle({"type": "save", "what": "keyframes", "path": "edited.json"})["unsaved"] is False
    editor.discard_recovery()
    assert not recovery.exists()


def test_the_keyframe_limit_is_stated(workspace):
    keys = Keyframes(linear=np.tile(np.eye(2), (MAX_KEYFRAMES + 1, 1, 1)), translation=np.zeros((MAX_KEYFRAMES + 1, 2)))
    with pytest.raises(InputError, match=f"at most {MAX_KEYFRAMES} keyframes, got {MAX_KEYFRAMES + 1}"):
        Editor(Scene(keys))


def test_edit_reads_standard_input(workspace):
    data = (workspace / "keys.json").read_bytes()
    root, token, process = start_editor(workspace, "-", "-o", "piped.json", stdin=data)
    try:
        _, body = status(f"{root}{token}/api/keyframes")
        np.testing.assert_array_equal(
            json.loads(body)["matrices"], load_scene(workspace / "keys.json").keyframes.matrices
        )
    finally:
        process.terminate()
        process.wait(timeout=20)


def move_over_websocket(root, token, index, shift):
    async def talk():
        async with aiohttp.ClientSession() as client:
            async with client.ws_connect(root.replace("http", "ws") + token + "/ws") as ws:
                await ws.receive_json()
                state = await ws.receive_json()
                matrix = np.array(state["keyframes"][index])
                matrix[:2, 2] += shift
                await ws.send_json({"type": "move", "index": index, "matrix": matrix.tolist(), "seq": 1})
                while (reply := await ws.receive_json())["seq"] != 1:
                    pass
                assert reply["type"] == "state"
                return matrix

    return asyncio.run(talk())


def interrupt(process):
    process.send_signal(signal.SIGINT)
    try:
        _, err = process.communicate(timeout=30)
    finally:
        if process.poll() is None:
            process.kill()
    return err


def test_ctrl_c_after_an_edit_keeps_it_and_resume_continues_it(workspace):
    root, token, process = start_editor(workspace, "keys.json", "-o", "out.json")
    moved = move_over_websocket(root, token, 1, [0.7, -0.2])
    err = interrupt(process)
    assert process.returncode == 130 and "affmotion: interrupted" in err
    recovery = workspace / "out.recovery.json"
    assert "out.recovery.json" in err and "--resume" in err
    np.testing.assert_array_equal(load_scene(recovery).keyframes.matrices[1], moved)
    np.testing.assert_allclose(load_motion(workspace / "out.json")(1.0), moved, atol=1e-12)
    assert load_scene(workspace / "keys.json").keyframes.matrices[1].tolist() != moved.tolist()  # never written
    # Starting again without --resume would lose them: refused; with it, the edit is there.
    assert main(["edit", "keys.json", "-o", "out.json", "--no-browser"]) == 2
    root, token, process = start_editor(workspace, "keys.json", "-o", "out.json", "--resume")
    try:
        _, body = status(f"{root}{token}/api/keyframes")
        np.testing.assert_array_equal(json.loads(body)["matrices"][1], moved)
    finally:
        interrupt(process)
    assert recovery.exists()  # still unsaved: kept again


def test_the_server_answers_null_deep_and_binary_messages_and_keeps_the_socket(server):
    root, token, _ = server

    async def talk():
        async with aiohttp.ClientSession() as client:
            async with client.ws_connect(root.replace("http", "ws") + token + "/ws") as ws:
                await ws.receive_json()
                state = await ws.receive_json()
                for text in ("null", "[" * 100_000 + "]" * 100_000, '{"type": "move", "index": 1, "matrix": 1e999}'):
                    await ws.send_str(text)
                    reply = await ws.receive_json()
                    assert reply["type"] == "error" and reply["message"], (text[:20], reply)
                await ws.send_bytes(b"\x00\x01")
                assert (await ws.receive_json())["type"] == "error"
                matrix = np.array(state["keyframes"][1])
                matrix[:2, 2] += 0.25
                await ws.send_json({"type": "move", "index": 1, "matrix": matrix.tolist(), "seq": 9})
                reply = await ws.receive_json()
                assert reply["type"] == "state" and reply["seq"] == 9
                return matrix

    matrix = asyncio.run(talk())
    _, body = status(f"{root}{token}/api/keyframes")
    np.testing.assert_array_equal(json.loads(body)["matrices"][1], matrix)
