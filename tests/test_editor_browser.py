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
from editor_helpers import start_editor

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


@pytest.fixture
def editor_page(browser, tmp_path, request):
    """An `affmotion edit` server for the example named by the test's parameter, and a page on it."""
    name = getattr(request, "param", "fig3")
    keys = make_workspace(tmp_path, name)
    root, token, process = start_editor(tmp_path, "keys.json", "-o", "out.json")
    page = browser.new_page(viewport={"width": 1200, "height": 760})
    errors = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    try:
        page.goto(f"{root}{token}/")
        page.wait_for_function("window.__editor && window.__editor.server !== null", timeout=30_000)
        yield page, f"{root}{token}/", keys, tmp_path, errors
    finally:
        page.close()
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
    page.evaluate("window.__editor.selected = 1")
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
    page.select_option("#key-select", "1")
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
    page.select_option("#key-select", "2")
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
