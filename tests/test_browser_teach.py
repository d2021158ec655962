"""The lesson app: server-side behaviour, ``twin teach`` serving, and one real browser session.

The browser test drives Debian's chromium (installed by .ci/run) with Playwright;
it fails, never skips, when chromium is missing.
"""

from __future__ import annotations

import io
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from viewer.app import LocalViserServer
from viewer.teach import TeachApp
from viewer.teach_draw import planar_from_ray

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
    "--disable-quic", "--no-first-run",
]  # fmt: skip


@pytest.fixture
def app() -> Iterator[TeachApp]:
    a = TeachApp(lesson=3, port=0, seed=5)
    try:
        yield a
    finally:
        a.close()


def test_local_only_server_without_share_link(app: TeachApp) -> None:
    assert isinstance(app.server, LocalViserServer)
    assert app.host == "127.0.0.1" and app.url == f"http://127.0.0.1:{app.port}"
    assert app.server.request_share_url() is None


def test_moving_a_contact_changes_labels_and_inputs(app: TeachApp) -> None:
    assert app.lesson.number == 3 and app.view.labels.plus is not None
    before = app.view.labels.plus.copy()
    app.move_handle("C2", (0.0, 0.5))  # snaps onto the top edge
    np.testing.assert_allclose(app.state.handle("C2"), [0.0, 0.08])
    assert app._handle_inputs["C2"].value == (0.0, 0.08)
    after = app.view.labels.plus
    assert after is not None and (after.shape != before.shape or not np.allclose(after, before))
    assert "labels: no · LP: no" in app.verdicts.content and "DISAGREE" not in app.verdicts.content
    # The GUI input drives the same path (viser runs the callback on assignment).
    app._handle_inputs["C1"].value = (-0.06, 0.03)
    app._handle_inputs["C2"].value = (0.06, 0.045)
    assert app.view.verdict("closure").by_labels == "yes" and app.view.labels.plus is None
    assert app.keyframe_dropdown.value == "antipodal: force closure"
    app._param_inputs["mu"].value = 0.0
    assert app.state.param("mu") == 0.0 and app.view.verdict("closure").by_labels == "no"


def test_dragging_a_gizmo_snaps_when_released(app: TeachApp) -> None:
    giz = app._gizmos["C2"]
    drag = app._gizmo_callback("C2")
    giz.position = (0.01, -0.004, 0.3)  # dragged in the X–Z plane, above the box
    drag(SimpleNamespace(phase="update"))
    np.testing.assert_allclose(app.state.handle("C2"), [0.01, 0.08])  # the contact follows
    np.testing.assert_allclose(giz.position, [0.01, -0.004, 0.3])  # the gizmo is left alone
    drag(SimpleNamespace(phase="end"))
    np.testing.assert_allclose(giz.position, [0.01, -0.004, 0.08])  # ... until released


def test_key_frames_lessons_and_the_disagreement_warning(
    app: TeachApp, monkeypatch: pytest.MonkeyPatch
) -> None:
    app.apply_keyframe("pm-point")
    assert app.view.labels.plus_minus is not None
    for n in range(1, 8):
        app.open_lesson(n)
        assert app.lesson_dropdown.value.startswith(f"{n}.")
        assert set(app._param_inputs) == {p.key for p in app.lesson.params}
        assert set(app._gizmos) == {h.key for h in app.lesson.handles}
    import twin.lesson_verdicts as model

    monkeypatch.setattr(model, "contains_lp", lambda g, w: False)
    app.open_lesson(6)
    app.apply_keyframe("stable")
    assert "The labels and the LP disagree on: static, dynamic" in app.verdicts.content


def test_exercises_by_buttons_and_clicks(app: TeachApp) -> None:
    app.set_mode("Exercises")
    assert app.mode == "Exercises" and app.exercise is not None
    assert not app.lesson_folder.visible and app.quiz_folder.visible
    answered = 0
    for _ in range(6):
        ex = app.exercise
        assert ex is not None and ex.seed == 5
        if ex.answer_mode == "yes_no":
            fb = app.answer(True)
        else:
            target = ex.scene.contacts[0].contact.point
            cam = np.array([target[0], -1.0, target[1]])  # looking along +y at the point
            app._on_click(SimpleNamespace(ray_origin=tuple(cam), ray_direction=(0.0, 1.0, 0.0)))
            fb = app.feedback
        assert fb is not None and fb.explanation in app.feedback_md.content
        answered += 1
        assert app.answer(True) is None  # one answer per exercise
        assert app.score.attempted == answered and f"{answered} correct" in app.score_md.content
        app.new_exercise()
    app.seed_input.value = 9
    assert app.seed == 9 and app.exercise_index == 0 and app.score.attempted == 0
    app.set_mode("Lessons")
    assert app.lesson_folder.visible and all(g.visible for g in app._gizmos.values())


def test_planar_from_ray() -> None:
    np.testing.assert_allclose(planar_from_ray((0.1, -2.0, 0.3), (0.0, 1.0, 0.0)), [0.1, 0.3])
    np.testing.assert_allclose(planar_from_ray((0.0, -1.0, 0.0), (1.0, 1.0, 2.0)), [1.0, 2.0])
    assert planar_from_ray((0.0, -1.0, 0.0), (1.0, 0.0, 0.0)) is None  # parallel
    assert planar_from_ray((0.0, -1.0, 0.0), (0.0, -1.0, 0.0)) is None  # pointing away


def test_cli_serves_on_the_next_port_when_busy_and_stops_on_ctrl_c() -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        proc = subprocess.Popen(
            [sys.executable, "-m", "twin", "teach", "3", "--port", str(port), "--seed", "4"],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        )  # fmt: skip
        try:
            line = proc.stdout.readline() if proc.stdout else ""
            assert line.startswith("twin teach: lesson 3 (Two contacts: the composite cone) at "
                                   "http://127.0.0.1:"), line  # fmt: skip
            used = int(line.split("http://127.0.0.1:")[1].split()[0])
            assert used != port  # the busy port was skipped, and the URL says so
            with socket.create_connection(("127.0.0.1", used), timeout=5):
                pass  # really listening there
            proc.send_signal(signal.SIGINT)
            _, err = proc.communicate(timeout=20)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 130 and err.strip().splitlines()[-1] == "twin teach: interrupted"


def _reddish(png: bytes) -> np.ndarray:
    """Mask of the '+' region's colour (red over the light background)."""
    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    return (a[..., 0] - a[..., 1] > 25) & (a[..., 0] - a[..., 2] > 25)


@pytest.mark.browser
def test_browser_moving_a_contact_in_lesson_3_changes_the_labels(app: TeachApp) -> None:
    if not CHROMIUM.exists():
        pytest.fail(f"{CHROMIUM} is missing: install Debian's chromium (.ci/run does)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS
        )
        try:
            page = browser.new_page(viewport={"width": 900, "height": 620})
            page.goto(app.url)
            c2 = page.get_by_label("C2 (x, y) m")  # the x input of C2's vector input
            c2.wait_for(timeout=30_000)
            canvas = page.locator("canvas").first
            canvas.screenshot()  # the first frame (shader compilation) is slow in SwiftShader
            shot0 = canvas.screenshot()
            before = app.view.labels.plus
            assert before is not None and _reddish(shot0).sum() > 200  # the + region is drawn
            c2.fill("0")
            c2.press("Enter")
            deadline = time.monotonic() + 15
            # the input's callback (viser's thread) moves the handle, then redraws the labels
            while time.monotonic() < deadline and (
                app.state.handle("C2")[0] != 0.0
                or getattr(app.view.labels.plus, "shape", None) == before.shape
            ):
                time.sleep(0.05)
            np.testing.assert_allclose(app.state.handle("C2"), [0.0, 0.08])  # snapped to the top
            after = app.view.labels.plus
            assert after is not None and after.shape != before.shape
            time.sleep(1.0)  # let the new meshes reach the page
            shot1 = canvas.screenshot()
            red0, red1 = _reddish(shot0), _reddish(shot1)
            changed = int((red0 ^ red1).sum())
            assert changed > 0.01 * red0.size, changed  # the + region moved on screen
            assert red1.sum() > 2 * red0.sum()  # ... and grew, as the labels say
        finally:
            browser.close()
