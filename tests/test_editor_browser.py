"""The editor in a real headless Chromium (Debian's package, driven by Playwright): drag, save, screenshots.

Skipped when Chromium or Playwright is missing, unless ``AFFMOTION_REQUIRE_BROWSER=1`` (CI sets it):
then a missing browser is a failure. Frame times while dragging are measured in the page and printed.
"""

import io
import os
import shutil
import statistics
import urllib.request

import numpy as np
import pytest

from affmotion import examples
from affmotion.io import Scene, load_motion, read_motion_with_info, save_keyframes
from editor_helpers import long_keyframes, start_editor

REQUIRED = os.environ.get("AFFMOTION_REQUIRE_BROWSER") == "1"


def _need(condition: bool, what: str) -> None:
    if not condition:
        if REQUIRED:
            pytest.fail(f"AFFMOTION_REQUIRE_BROWSER=1 but {what}")
        pytest.skip(what)


@pytest.fixture(scope="module")
def browser():
    executable = shutil.which("chromium") or shutil.which("chromium-browser")
    _need(executable is not None, "no chromium on PATH (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _need(False, "playwright is not installed (pip install playwright)")
    with sync_playwright() as playwright:
        launched = playwright.chromium.launch(executable_path=executable, args=["--no-sandbox"])
        yield launched
        launched.close()


def make_workspace(folder, name):
    ex = examples.get(name)
    save_keyframes(Scene(ex.keyframes.with_times("uniform"), shape=ex.shape), folder / "keys.json")
    return ex.keyframes.with_times("uniform")


def open_page(browser, root, token):
    page = browser.new_page(viewport={"width": 1200, "height": 760})
    errors = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.goto(f"{root}{token}/")
    page.wait_for_function("window.__editor && window.__editor.server !== null", timeout=60_000)
    return page, errors


@pytest.fixture
def editor_page(browser, tmp_path, request):
    """An `affmotion edit` server for the example named by the test's parameter, and a page on it."""
    name = getattr(request, "param", "fig3")
    keys = make_workspace(tmp_path, name)
    root, token, process = start_editor(tmp_path, "keys.json", "-o", "out.json")
    try:
        page, errors = open_page(browser, root, token)
        yield page, f"{root}{token}/", keys, tmp_path, errors
        page.close()
    finally:
        process.terminate()
        process.wait(timeout=20)


def fetch_motion(base):
    with urllib.request.urlopen(base + "api/motion", timeout=10) as response:
        return read_motion_with_info(response.read())[0]


def fetch_keyframes(base):
    import json

    with urllib.request.urlopen(base + "api/keyframes", timeout=10) as response:
        data = json.loads(response.read())
    return np.array(data["times"]), np.array(data["matrices"])


def drag(page, start, offset, steps=40):
    """Press at ``start`` (client px), move by ``offset`` in ``steps`` mouse events about a frame apart, release."""
    x, y = start
    page.mouse.move(x, y)
    page.mouse.down()
    for k in range(1, steps + 1):
        page.mouse.move(x + offset[0] * k / steps, y + offset[1] * k / steps)
        page.wait_for_timeout(8)
    page.mouse.up()
    page.wait_for_function("window.__editor.idle()", timeout=20_000)
    page.wait_for_timeout(100)


def frame_report(page, label):
    times = page.evaluate("window.__editor.frameTimes")
    draws = page.evaluate("window.__editor.drawTimes")
    assert len(times) >= 10, times
    median, worst = statistics.median(times), max(times)
    slow = sum(t > 1000 / 60 * 1.5 for t in times)
    print(
        f"\n{label}: {len(times)} frames while dragging, median {median:.1f} ms ({1000 / median:.0f} fps), "
        f"95th percentile {np.percentile(times, 95):.1f} ms, worst {worst:.1f} ms, {slow} slower than 25 ms; "
        f"drawing median {statistics.median(draws):.2f} ms"
    )
    return median


def not_blank(png: bytes) -> tuple[float, int]:
    """Fraction of pixels that differ from the background (the corner's colour), and distinct colours."""
    from PIL import Image

    image = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    background = image[0, 0]
    differ = np.any(np.abs(image - background) > 24, axis=-1)
    colours = np.unique(image.reshape(-1, 3) // 16, axis=0).shape[0]
    return float(differ.mean()), colours


def test_drag_a_keyframe_moves_the_served_motion_and_saves_it(editor_page):
    page, base, keys, folder, errors = editor_page
    before = fetch_motion(base)
    start = page.evaluate("window.__editor.handlePosition(1, 'translate')")
    drag(page, start, (90, -45))
    median = frame_report(page, "fig3 translate drag")
    times, matrices = fetch_keyframes(base)
    moved = matrices[1]
    assert np.linalg.norm(moved[:2, 2] - keys.translation[1]) > 0.1  # it moved
    np.testing.assert_array_equal(moved[:2, :2], keys.linear[1])
    np.testing.assert_array_equal(matrices[[0, 2, 3]], keys.matrices[[0, 2, 3]])
    after = fetch_motion(base)
    assert not np.allclose(after.coefficients, before.coefficients)
    np.testing.assert_allclose(after(times[1]), moved, atol=1e-12)
    np.testing.assert_allclose(after(times), matrices, atol=1e-12)
    # A rotation handle next: the linear part turns.
    start = page.evaluate("window.__editor.handlePosition(1, 'rotate')")
    drag(page, start, (30, 60), steps=20)
    _, matrices = fetch_keyframes(base)
    assert not np.allclose(matrices[1][:2, :2], keys.linear[1])
    np.testing.assert_allclose(np.linalg.det(matrices[1][:2, :2]), np.linalg.det(keys.linear[1]), rtol=1e-9)
    assert page.evaluate("window.__editor.server.converged")
    # Save the motion with the page's button: the -o file loads and is the served motion.
    page.click("#save-motion")
    page.wait_for_function("document.getElementById('message').textContent.startsWith('written')", timeout=20_000)
    saved = load_motion(folder / "out.json")
    np.testing.assert_array_equal(saved.coefficients, fetch_motion(base).coefficients)
    np.testing.assert_allclose(saved(times[1]), matrices[1], atol=1e-12)
    assert errors == []
    assert median <= 34.0, f"the page drew at {1000 / median:.0f} fps while dragging"  # >= 30 fps even here


def test_refusals_show_on_the_page_and_the_session_stays_usable(editor_page):
    page, base, keys, folder, errors = editor_page
    # A singular drag: the x-axis handle pulled onto the centre makes the first column vanish.
    tip = page.evaluate("window.__editor.handlePosition(1, 'scale_x')")
    centre = page.evaluate("window.__editor.handlePosition(1, 'translate')")
    page.evaluate("window.__editor.select(1)")
    drag(page, tip, (centre[0] - tip[0], centre[1] - tip[1]), steps=10)
    message = page.text_content("#message")
    assert "singular" in message, message
    # A NaN keyframe sent over the page's own websocket (JSON turns NaN into null).
    page.evaluate("window.__editor.send({type: 'move', index: 2, matrix: [[NaN, 0, 0], [0, 1, 0], [0, 0, 1]]})")
    page.wait_for_function("document.getElementById('message').textContent.includes('real number')", timeout=10_000)
    # A save path outside the working directory.
    page.fill("#keys-path", "../outside.json")
    page.click("#save-keys")
    page.wait_for_function("document.getElementById('message').textContent.includes('Refusing')", timeout=10_000)
    assert not (folder.parent / "outside.json").exists()
    page.fill("#keys-path", "keys.json")
    page.click("#save-keys")
    page.wait_for_function("document.getElementById('message').textContent.includes('input file')", timeout=10_000)
    # Still usable: a translate drag goes through, and the server's keyframes are finite and regular.
    start = page.evaluate("window.__editor.handlePosition(2, 'translate')")
    drag(page, start, (-40, 30), steps=10)
    times, matrices = fetch_keyframes(base)
    assert np.all(np.isfinite(matrices))
    assert abs(np.linalg.det(matrices[1][:2, :2])) > 1e-3
    assert not np.allclose(matrices[2], keys.matrices[2])
    np.testing.assert_allclose(fetch_motion(base)(times), matrices, atol=1e-12)
    assert errors == []


def test_add_delete_undo_and_configure_from_the_page(editor_page):
    page, base, _, _, errors = editor_page

    def count():
        return len(fetch_keyframes(base)[0])

    page.click("#add")
    page.wait_for_function("window.__editor.server.keyframes.length === 5", timeout=20_000)
    assert count() == 5
    page.click("#delete")
    page.wait_for_function("window.__editor.server.keyframes.length === 4", timeout=20_000)
    page.click("#undo")
    page.wait_for_function("window.__editor.server.keyframes.length === 5", timeout=20_000)
    page.select_option("#order", "1")
    page.fill("#energy", "0.1")
    page.select_option("#knots", "1")
    page.click("#apply")
    page.wait_for_function(
        "window.__editor.server.order === 1 && window.__editor.server.energy === 0.1", timeout=30_000
    )
    state = page.evaluate("window.__editor.server")
    assert state["knots_per_interval"] == 1 and state["converged"]
    assert float(page.text_content("#ratio")) >= 1.0
    assert errors == []


@pytest.mark.parametrize("editor_page", ["fig3", "fig4"], indirect=True)
def test_screenshot_of_the_canvas_is_not_blank(editor_page):
    page, _, keys, _, errors = editor_page
    if keys.dim == 3:
        page.wait_for_function("window.__editor.three !== null", timeout=30_000)
    page.wait_for_timeout(500)
    covered, colours = not_blank(page.locator("#scene").screenshot())
    print(f"\n{keys.dim}D canvas: {covered:.1%} of the pixels drawn, {colours} colours")
    assert covered > 0.01 and colours >= 6
    covered, colours = not_blank(page.locator("#inner").screenshot())
    assert covered > 0.005 and colours >= 4
    assert errors == []


@pytest.mark.parametrize("editor_page", ["fig4"], indirect=True)
def test_3d_gizmo_drag_moves_the_keyframe(editor_page):
    page, base, keys, _, errors = editor_page
    page.wait_for_function("window.__editor.three !== null", timeout=30_000)
    page.evaluate("window.__editor.select(1)")
    page.wait_for_timeout(300)
    start = page.evaluate("window.__editor.gizmoPosition()")
    drag(page, start, (60, -30), steps=20)
    median = frame_report(page, "fig4 gizmo drag (software WebGL)")
    assert median <= 34.0, f"the page drew at {1000 / median:.0f} fps while dragging"  # >= 30 fps even in software
    times, matrices = fetch_keyframes(base)
    assert not np.allclose(matrices[1][:3, 3], keys.translation[1])
    np.testing.assert_allclose(matrices[1][:3, :3], keys.linear[1], atol=1e-9)
    np.testing.assert_allclose(fetch_motion(base)(times), matrices, atol=1e-12)
    assert errors == []


def test_two_drags_are_two_undo_steps(editor_page):
    page, base, keys, _, errors = editor_page
    for offset in ((40, 0), (0, 40)):
        start = page.evaluate("window.__editor.handlePosition(2, 'translate')")
        drag(page, start, offset, steps=8)
    after_two = fetch_keyframes(base)[1][2]
    page.click("#undo")
    page.wait_for_function("window.__editor.idle() && window.__editor.server.can_redo", timeout=20_000)
    after_one = fetch_keyframes(base)[1][2]
    assert not np.allclose(after_one, after_two) and not np.allclose(after_one, keys.matrices[2])
    page.click("#undo")
    page.wait_for_function("!window.__editor.server.can_undo", timeout=20_000)
    np.testing.assert_array_equal(fetch_keyframes(base)[1][2], keys.matrices[2])
    assert errors == []


@pytest.mark.parametrize("editor_page", ["fig4"], indirect=True)
def test_3d_gizmo_rotation_and_scale_act_about_the_keyframe_origin(editor_page):
    page, base, keys, _, errors = editor_page
    page.wait_for_function("window.__editor.three !== null", timeout=30_000)
    page.evaluate("window.__editor.select(2)")
    # What the gizmo does to its object during a drag, done directly: a turn about z by 0.3 and a
    # stretch of x by 1.2, in the world's axes, about the keyframe's origin.
    page.evaluate(
        """() => {
        const t = window.__editor.three;
        t.gizmo.dispatchEvent({type: 'dragging-changed', value: true});
        t.handle.rotation.z = 0.3;
        t.handle.scale.x = 1.2;
        t.gizmo.dispatchEvent({type: 'objectChange'});
        t.gizmo.dispatchEvent({type: 'dragging-changed', value: false});
    }"""
    )
    page.wait_for_function("window.__editor.idle() && window.__editor.server.can_undo", timeout=20_000)
    times, matrices = fetch_keyframes(base)
    c, s = np.cos(0.3), np.sin(0.3)
    turn = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.diag([1.2, 1.0, 1.0])
    np.testing.assert_allclose(matrices[2][:3, :3], turn @ keys.linear[2], atol=1e-12)
    np.testing.assert_allclose(matrices[2][:3, 3], keys.translation[2], atol=1e-12)
    np.testing.assert_allclose(fetch_motion(base)(times), matrices, atol=1e-12)
    assert errors == []


# --- the timeline, the numbers, navigation -----------------------------------------------------------


def wait_idle(page):
    page.wait_for_function("window.__editor.idle()", timeout=60_000)


def test_dragging_a_time_handle_retimes_the_keyframe_and_the_motion(editor_page):
    page, base, keys, _, errors = editor_page
    before = fetch_motion(base)
    start = page.evaluate("window.__editor.timeHandlePosition(1)")
    width = page.evaluate("document.getElementById('timeline').clientWidth")
    drag(page, start, (60, 0), steps=12)
    times, matrices = fetch_keyframes(base)
    expected = 1.0 + 60 * 3.0 / (width - 20)  # the timeline shows [0, 3] on its width less 10 px each side
    assert times[1] == pytest.approx(expected, abs=0.02) and times[1] > 1.1
    np.testing.assert_array_equal(times[[0, 2, 3]], [0.0, 2.0, 3.0])
    np.testing.assert_array_equal(matrices, keys.matrices)  # the values stay, their time moved
    after = fetch_motion(base)
    np.testing.assert_allclose(after(times), matrices, atol=1e-12)
    assert np.abs(after(np.linspace(0, 3, 31)) - before(np.linspace(0, 3, 31))).max() > 1e-3
    page.click("#undo")  # the whole drag is one step
    page.wait_for_function("window.__editor.server.times[1] === 1", timeout=20_000)
    assert errors == []


def test_scrubbing_and_playing_draw_the_motion_at_the_playhead(editor_page):
    page, base, _, _, errors = editor_page
    motion = fetch_motion(base)
    start = page.evaluate("window.__editor.rulerPosition(0.5)")
    width = page.evaluate("document.getElementById('timeline').clientWidth")
    drag(page, start, (90, 0), steps=10)
    t = page.evaluate("window.__editor.playhead")
    assert t == pytest.approx(0.5 + 90 * 3.0 / (width - 20), abs=1e-6)
    page.wait_for_timeout(100)
    drawn = np.array(page.evaluate("window.__editor.drawnPose"))
    np.testing.assert_allclose(drawn, motion(t), atol=1e-12)
    assert float(page.input_value("#playhead")) == pytest.approx(t, rel=1e-6)
    page.select_option("#speed", "2")
    page.click("#play")
    page.wait_for_timeout(600)
    page.click("#play")
    played = page.evaluate("window.__editor.playhead")
    assert played != pytest.approx(t, abs=0.5)  # 2 time units a second, looping over [0, 3]
    drawn = np.array(page.evaluate("window.__editor.drawnPose"))
    np.testing.assert_allclose(drawn, motion(played), atol=1e-12)
    assert errors == []


def test_typing_a_value_moves_the_keyframe_like_a_drag(editor_page):
    page, base, keys, _, errors = editor_page
    page.evaluate("window.__editor.select(2)")
    page.fill("#field-x", "1.5")
    page.press("#field-x", "Enter")
    page.wait_for_function("window.__editor.server.keyframes[2][0][2] === 1.5", timeout=20_000)
    times, matrices = fetch_keyframes(base)
    assert matrices[2][0, 2] == 1.5
    np.testing.assert_allclose(matrices[2][:2, :2], keys.linear[2], atol=1e-12)
    np.testing.assert_allclose(fetch_motion(base)(times[2]), matrices[2], atol=1e-12)
    # An angle: the linear part turns to it, its scales and shear stay (L = R(angle) U).
    page.fill("#field-angle", "30")
    page.press("#field-angle", "Enter")
    page.wait_for_function("Math.abs(window.__editor.decompose(window.__editor.server.keyframes[2]).angle - 30) < 1e-9")
    _, matrices = fetch_keyframes(base)
    _, r = np.linalg.qr(keys.linear[2])
    signs = np.sign(np.diag(r))
    upper = signs[:, None] * r
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    np.testing.assert_allclose(matrices[2][:2, :2], np.array([[c, -s], [s, c]]) @ upper, atol=1e-12)
    np.testing.assert_allclose(fetch_motion(base)(times[2]), matrices[2], atol=1e-12)
    # A bad number is refused on the page and nothing is sent.
    page.fill("#field-sx", "")
    page.press("#field-sx", "Enter")
    assert "expected a number" in page.text_content("#message")
    page.click("#undo")
    page.wait_for_function("window.__editor.server.keyframes[2][0][2] === 1.5", timeout=20_000)
    assert errors == []


def test_zoom_pan_fit_show_hide_and_multi_select_in_2d(editor_page):
    page, base, keys, _, errors = editor_page
    box = page.locator("#scene").bounding_box()
    scale = page.evaluate("window.__editor.view.scale")
    page.mouse.move(box["x"] + 300, box["y"] + 300)
    page.mouse.wheel(0, -400)
    page.wait_for_timeout(100)
    assert page.evaluate("window.__editor.view.scale") > 1.5 * scale
    page.keyboard.press("f")
    assert page.evaluate("window.__editor.view.scale") == pytest.approx(scale)
    page.uncheck("#show-paths")
    page.uncheck("#show-ghosts")
    assert page.evaluate("window.__editor.show.paths || window.__editor.show.ghosts") is False
    # Shift-click selects a second keyframe; dragging one moves both by the same amount.
    page.evaluate("window.__editor.select(1)")
    x, y = page.evaluate("window.__editor.handlePosition(2, 'translate')")
    page.keyboard.down("Shift")
    page.mouse.click(x, y)
    page.keyboard.up("Shift")
    assert sorted(page.evaluate("window.__editor.selected")) == [1, 2]
    drag(page, page.evaluate("window.__editor.handlePosition(1, 'translate')"), (50, 30), steps=10)
    times, matrices = fetch_keyframes(base)
    shift1, shift2 = matrices[1][:2, 2] - keys.translation[1], matrices[2][:2, 2] - keys.translation[2]
    assert np.linalg.norm(shift1) > 0.1
    np.testing.assert_allclose(shift1, shift2, atol=1e-12)
    np.testing.assert_allclose(fetch_motion(base)(times), matrices, atol=1e-12)
    assert errors == []


@pytest.mark.parametrize("editor_page", ["fig4"], indirect=True)
def test_3d_click_picks_a_keyframe(editor_page):
    page, _, _, _, errors = editor_page
    page.wait_for_function("window.__editor.three !== null && window.__editor.three.keys !== null", timeout=30_000)
    page.wait_for_timeout(300)
    x, y = page.evaluate("window.__editor.keyPosition(3)")
    page.mouse.click(x, y)
    assert page.evaluate("window.__editor.selected") == [3]
    x, y = page.evaluate("window.__editor.keyPosition(2)")
    page.keyboard.down("Shift")
    page.mouse.click(x, y)
    page.keyboard.up("Shift")
    assert page.evaluate("window.__editor.selected") == [2, 3]
    assert page.text_content("#selection").startswith("2 (+1")
    assert errors == []


# --- nothing lost, bad messages ----------------------------------------------------------------------


def test_a_huge_pose_is_an_error_on_the_page_and_the_next_drag_works(editor_page):
    page, base, keys, _, errors = editor_page
    for huge in ("1e200", "1e308"):
        page.evaluate(
            f"window.__editor.send({{type: 'move', index: 1, matrix: [[{huge}, 0, 0], [0, {huge}, 0], [0, 0, 1]]}})"
        )
        page.wait_for_function(f"window.__editor.errors.length >= {1 if huge == '1e200' else 2}", timeout=10_000)
        assert page.get_attribute("#message", "class") == "error"
    page.evaluate("window.__editor.send({type: 'move', index: 'x'})")
    page.wait_for_function("window.__editor.errors.length >= 3", timeout=10_000)
    np.testing.assert_array_equal(fetch_keyframes(base)[1], keys.matrices)
    drag(page, page.evaluate("window.__editor.handlePosition(1, 'translate')"), (40, 20), steps=8)
    times, matrices = fetch_keyframes(base)
    assert not np.allclose(matrices[1], keys.matrices[1])
    np.testing.assert_allclose(fetch_motion(base)(times), matrices, atol=1e-12)
    assert errors == []


def test_closing_with_unsaved_edits_asks_and_an_existing_file_needs_a_confirmation(editor_page):
    page, _, _, folder, errors = editor_page
    drag(page, page.evaluate("window.__editor.handlePosition(1, 'translate')"), (30, 0), steps=6)
    assert page.evaluate("window.__editor.server.unsaved")
    (folder / "taken.glb").write_bytes(b"someone else's")
    page.fill("#export-path", "taken.glb")
    page.click("#export")
    page.wait_for_selector("#confirm:not([hidden])", timeout=10_000)
    assert "exists" in page.text_content("#confirm-text")
    assert (folder / "taken.glb").read_bytes() == b"someone else's"
    page.click("#confirm-yes")
    page.wait_for_function("document.getElementById('message').textContent.startsWith('written')", timeout=30_000)
    assert (folder / "taken.glb").read_bytes()[:4] == b"glTF"
    # The page's beforeunload handler asks (headless Chromium closes without showing the dialog, so the
    # event is dispatched here: the handler cancels it while edits are unsaved, and lets it be after a save).
    leaving = "(() => { const e = new Event('beforeunload', {cancelable: true}); dispatchEvent(e); return e.defaultPrevented; })()"
    assert page.evaluate("window.__editor.server.unsaved") and page.evaluate(leaving)
    page.click("#save-keys")
    page.wait_for_function("!window.__editor.server.unsaved", timeout=20_000)
    assert not page.evaluate(leaving)
    assert errors == []


def test_an_edit_then_ctrl_c_leaves_the_edit_in_the_recovery_file(browser, tmp_path):
    keys = make_workspace(tmp_path, "fig3")
    root, token, process = start_editor(tmp_path, "keys.json", "-o", "out.json")
    try:
        page, errors = open_page(browser, root, token)
        drag(page, page.evaluate("window.__editor.handlePosition(2, 'translate')"), (-40, 30), steps=8)
        edited = np.array(page.evaluate("window.__editor.server.keyframes[2]"))
        page.wait_for_timeout(600)  # the autosave (0.3 s after a change)
        from affmotion.io import load_scene

        np.testing.assert_array_equal(load_scene(tmp_path / "out.recovery.json").keyframes.matrices[2], edited)
        page.close()
    finally:
        import signal

        process.send_signal(signal.SIGINT)
        _, err = process.communicate(timeout=30)
    assert process.returncode == 130 and "--resume" in err
    from affmotion.io import load_scene

    recovered = load_scene(tmp_path / "out.recovery.json").keyframes
    np.testing.assert_array_equal(recovered.matrices[2], edited)
    assert not np.allclose(edited, keys.matrices[2])
    np.testing.assert_allclose(load_motion(tmp_path / "out.json")(2.0), edited, atol=1e-12)
    assert errors == []


# --- size: 2000 keyframes ------------------------------------------------------------------------------


def test_2000_keyframes_load_drag_settle_to_the_optimum_and_play(browser, tmp_path):
    from affmotion import EditSession

    keys = long_keyframes(2000)
    save_keyframes(Scene(keys), tmp_path / "long.json")
    root, token, process = start_editor(tmp_path, "long.json", "--knots-per-interval", "1")
    try:
        page, errors = open_page(browser, root, token)
        base = f"{root}{token}/"
        assert page.evaluate("window.__editor.server.keyframes.length") == 2000
        # Zoom onto keyframe 1000 (the whole walk is on the screen at first), then drag it.
        page.evaluate(
            """() => { const e = window.__editor, m = e.server.keyframes[1000];
            e.view.scale *= 8; const [u, v] = [e.view.ox + e.view.scale * m[0][2], e.view.oy - e.view.scale * m[1][2]];
            e.view.ox += 400 - u; e.view.oy += 300 - v; e.select(1000); e.dirty = true; }"""
        )
        page.wait_for_timeout(200)
        drag(page, page.evaluate("window.__editor.handlePosition(1000, 'translate')"), (60, -40), steps=40)
        median = frame_report(page, "2000 keyframes (2D) translate drag")
        rtt = page.evaluate("window.__editor.handlerTimes.slice(-40)")
        print(f"  page's handling of a state: median {statistics.median(rtt):.2f} ms")
        page.wait_for_function("window.__editor.settled()", timeout=120_000)
        times, matrices = fetch_keyframes(base)
        moved = matrices[1000]
        assert np.linalg.norm(moved[:2, 2] - keys.translation[1000]) > 0.05
        served = fetch_motion(base)
        np.testing.assert_allclose(served(times), matrices, atol=1e-11)
        page.wait_for_timeout(300)
        np.testing.assert_array_equal(page.evaluate("window.__editor.server.keyframes[1000]"), moved)
        # At rest the served motion is the whole problem's optimum: as a session that settles every move.
        reference = EditSession(keys, knots_per_interval=1)
        reference.move(1000, moved)
        state = page.evaluate("window.__editor.server")
        # (R* is not convex: settling from the window may find another, lower, local optimum; never a worse one.)
        assert state["converged"] and state["settled"] and state["value"] <= reference.value * (1 + 1e-9)
        if state["value"] == pytest.approx(reference.value, rel=1e-9):  # the same optimum: the same motion
            # The linear parts: R* does not depend on the translations, which spread the move over the window.
            np.testing.assert_allclose(
                served.coefficients[:, :, :2], reference.motion.coefficients[:, :, :2], atol=1e-6
            )
        # Playing over all 2000 keyframes.
        page.select_option("#speed", "16")
        page.click("#play")
        page.wait_for_timeout(1500)
        page.click("#play")
        played = page.evaluate("window.__editor.playTimes")
        draws = page.evaluate("window.__editor.drawTimes")
        print(
            f"\n2000 keyframes (2D) playing: {len(played)} frames, median {statistics.median(played):.1f} ms, "
            f"95th percentile {np.percentile(played, 95):.1f} ms; drawing median {statistics.median(draws):.2f} ms"
        )
        t = page.evaluate("window.__editor.playhead")
        np.testing.assert_allclose(page.evaluate("window.__editor.drawnPose"), served(t), atol=1e-11)
        assert errors == []
        assert median <= 34.0, f"the page drew at {1000 / median:.0f} fps while dragging"
        page.close()
    finally:
        process.terminate()
        process.wait(timeout=20)
