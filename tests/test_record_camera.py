"""``twin record --device camera:SRC`` and the camera of ``twin record --emulate dynamic``.

The camera stream (hardware/camera_stream.py) reads frames from OpenCV (a video
file here: no camera device exists on the test machine) or from the emulated
camera (hardware/camera_realtime.py, frames rendered from the sim2d dynamic pick),
tracks the ArUco marker and records the object's pose and the JPEG frames.
Error bounds are about twice what was measured (docs/recording-devices.md).
"""

from __future__ import annotations

import contextlib
import json
import math
import re
import threading
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest

from hardware.camera import CameraError
from hardware.camera_calib import default_calibration
from hardware.camera_emulator import CameraEmulator, MarkerSpec, RenderOptions, fit_camera
from hardware.camera_realtime import RealtimeCamera
from hardware.camera_sources import (
    LoopedPoseSource,
    PoseSourceError,
    SampledPoseSource,
    TippingPoseSource,
)
from hardware.camera_stream import IMAGE_TOPIC, POSE_TOPIC, camera_settings
from hardware.emulated_dynamic import (
    DynamicRigConfig,
    build_scenario,
    dynamic_sim_contract,
    start_dynamic_rig,
)
from hardware.sources import (
    RECORDER_EVENTS_TOPIC,
    DeviceSpecError,
    parse_device_spec,
    parse_device_specs,
)
from recorder.reader import TrialFile
from twin.cli import main
from twin.library import planar_object

FPS = 30.0
#: Measured: video-file poses within 0.18 mm of the truth; emulated dynamic pick within
#: 0.95 mm (RMS 0.50 mm) and 0.15° of the simulated object pose.
FILE_POS_M, EMU_POS_M, EMU_THETA_RAD = 1e-3, 2.5e-3, math.radians(0.5)
#: The rig runs in real time: on a loaded machine a frame is stamped late now and then,
#: and the bar moves at up to ~1 m/s (one clean-clone CI run: twin compare's pose max
#: 5.2 mm, RMS 0.78 mm). Bounds on whole-trial comparisons are on the RMS, with the
#: maximum given LATE_FACTOR more room.
LATE_FACTOR = 4.0


def _record(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, Any, str]:
    code = main(["record", *argv])
    cap = capsys.readouterr()
    out: Any = cap.out
    if code == 0 and "--json" in argv:
        out = json.loads(cap.out)
    return code, out, cap.err


def _guards(tf: TrialFile) -> list[Any]:
    return [e for e in tf.recorder_events() if e.guard.startswith("device camera")]


# --------------------------------------------------------------------------- specs


def test_camera_options_are_parsed(tmp_path: Path) -> None:
    cal = tmp_path / "cam.json"
    default_calibration(640, 480).save(cal)
    s = camera_settings(
        parse_device_spec(
            f"camera:0,marker=0.04,calib={cal},id=7,dict=DICT_5X5_50,offset=0:0.2155,"
            "images=0,quality=60,fps=25"
        )
    )
    assert (s.marker_size_m, s.marker_id, s.dictionary, s.offset) == (0.04, 7, "DICT_5X5_50",
                                                                      (0.0, 0.2155))  # fmt: skip
    assert (s.images, s.jpeg_quality, s.fps, s.calibration_file) == (False, 60, 25.0, str(cal))
    assert s.calibration is not None and s.calibration.image_size == (640, 480)
    d = camera_settings(parse_device_spec("camera:clip.mp4,marker=0.06"))
    assert (d.marker_id, d.offset, d.images, d.calibration) == (None, (0.0, 0.0), True, None)
    (spec,) = parse_device_specs(["camera:clip.mp4,marker=0.06"])
    assert (spec.kind, spec.target, spec.name) == ("camera", "clip.mp4", "camera")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("camera:0", r"give the marker size, marker=M .* e\.g\. camera:0,marker=0\.06"),
        ("camera:0,marker=60", r"marker is the side in metres \(0\.06 for 60 mm\), got 60"),
        ("camera:0,marker=-1", r"marker must be a number > 0, got '-1'"),
        ("camera:0,marker=0.06,offset=0.1", r"offset must be X:Y .*, got '0\.1'"),
        ("camera:0,marker=0.06,id=x", r"id must be an integer >= 0, got 'x'"),
        ("camera:0,marker=0.06,id=50", r"marker id must be in 0\.\.49 for DICT_4X4_50, got 50"),
        ("camera:0,marker=0.06,dict=DICT_9X9", r"unknown ArUco dictionary 'DICT_9X9'"),
        ("camera:0,marker=0.06,images=yes", r"images must be 0 or 1, got 'yes'"),
        ("camera:0,marker=0.06,quality=0", r"quality must be 1\.\.100, got '0'"),
        ("camera:0,marker=0.06,calib=/nonexistent.json", r"calibration file not found"),
        ("camera:0,marker=0.06,zoom=2", r"bad option 'zoom=2'; camera takes name=\.\.\."),
    ],
)
def test_bad_camera_options_say_what_was_expected(text: str, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        camera_settings(parse_device_spec(text))


def test_one_camera_per_recording() -> None:
    with pytest.raises(DeviceSpecError, match=r"one camera per recording .* 'camera:1,"):
        parse_device_specs(["camera:0,marker=0.06", "camera:1,marker=0.06"])


def test_looped_pose_source_follows_the_arm_s_timeline() -> None:
    inner = SampledPoseSource(
        np.array([0.0, 1.0]), np.array([0.0, 1.0]), np.zeros(2), np.array([0.0, 0.5])
    )
    src = LoopedPoseSource(inner, delay_s=0.5, period_s=1.5)
    for t, scene in ((0.0, 0.0), (0.5, 0.0), (1.0, 0.5), (1.75, 1.25), (2.25, 0.25)):
        assert src.scene_time(t) == pytest.approx(scene)
    assert src.pose_at(1.0) == pytest.approx((0.5, 0.0, 0.25))
    assert src.pose_at(1.75) == pytest.approx((1.0, 0.0, 0.5))  # held at the end
    with pytest.raises(PoseSourceError, match=r"loop period must be > 0 and >= the source's span"):
        LoopedPoseSource(inner, delay_s=0.0, period_s=0.5)


# --------------------------------------------------------------------------- a video file


@pytest.fixture(scope="module")
def clip(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A 31-frame MJPG video (cv2.VideoWriter) of a 30° tip, marker covered 0.2–0.3 s."""
    d = tmp_path_factory.mktemp("clip")
    obj = planar_object("t51-03-aluminum-8020")
    com = (float(obj.com[0]), float(obj.com[1]))
    source = TippingPoseSource.for_object(obj, theta_max_rad=math.radians(30), duration_s=0.6)
    marker = MarkerSpec(offset=com)
    cal = fit_camera(source, outline=obj.polygon.vertices, marker=marker)
    options = RenderOptions(noise_std=2.0, blur_px=0.7, hidden=((0.2, 0.3),))
    emu = CameraEmulator(
        source, calibration=cal, outline=obj.polygon.vertices, marker=marker, options=options
    )
    truth = emu.write_video(d / "clip.avi", fps=FPS)
    cal.save(d / "cam.json")
    return {"dir": d, "truth": truth, "com": com}


def test_a_video_file_records_one_pose_per_frame_with_the_marker(
    capsys: pytest.CaptureFixture[str], clip: dict[str, Any]
) -> None:
    d, truth = clip["dir"], clip["truth"]
    out = d / "v.mcap"
    spec = f"camera:{d / 'clip.avi'},marker=0.06,calib={d / 'cam.json'},offset=0:{clip['com'][1]}"
    code, data, err = _record(capsys, "--device", spec, "--out", str(out), "--duration", "1.6",
                              "--json")  # fmt: skip
    assert code == 0, err
    assert "recording MEASURED dynamic trial" in err
    n, hidden = int(truth.t.size), int(np.count_nonzero(~truth.visible))
    assert (n, hidden) == (31, 4)
    stats = data["session"]["devices"]["camera"]["stats"]
    assert (stats["frames"], stats["tracked"], stats["no_marker"], stats["images"]) == (
        n, n - hidden, hidden, n,
    )  # fmt: skip
    with TrialFile(out) as tf:
        assert tf.spec is not None and not tf.spec.synthetic
        assert tf.spec.parameters["camera"]["frame"] == "world"
        poses = [m.payload for m in tf.iter_messages(topics=[POSE_TOPIC])]
        images = [m.payload for m in tf.iter_messages(topics=[IMAGE_TOPIC])]
        events = _guards(tf)
        meas = tf.read()["measured"]
    assert len(images) == n and len(poses) == n - hidden
    first = cv2.imdecode(np.frombuffer(images[0].data, np.uint8), cv2.IMREAD_GRAYSCALE)
    assert images[0].format == "jpeg" and first is not None and first.shape == (480, 640)
    frames = [round(p["device_time_s"] * FPS) for p in poses]  # device clock: k / fps
    assert frames == [k for k in range(n) if truth.visible[k]]  # nothing invented
    for p, k in zip(poses, frames, strict=True):
        assert p["tracker"] == "aruco"
        assert math.hypot(p["x_m"] - truth.x[k], p["y_m"] - truth.y[k]) < FILE_POS_M
        assert abs(p["theta_rad"] - truth.theta[k]) < math.radians(0.3)
    t, _ = meas.valid("object.x")  # the reader's measured source
    assert len(t) == n - hidden and np.all(np.diff(t) > 0)
    kinds = [(e.source, e.target) for e in events]
    assert kinds == [("tracking", "no_marker"), ("no_marker", "tracking"), ("streaming", "ended")]
    lost, found, ended = events
    assert lost.values["frame"] == 6 and found.values["frames"] == hidden
    assert ended.values == {"frames": n, "tracked": n - hidden, "no_marker": hidden}


def test_a_truncated_video_is_reported_unreadable(
    capsys: pytest.CaptureFixture[str], clip: dict[str, Any]
) -> None:
    d = clip["dir"]
    data = (d / "clip.avi").read_bytes()
    (d / "half.avi").write_bytes(data[: len(data) // 2])
    out = d / "half.mcap"
    code, _, err = _record(capsys, "--device", f"camera:{d / 'half.avi'},marker=0.06",
                           "--out", str(out), "--duration", "1.2")  # fmt: skip
    assert code == 0, err
    with TrialFile(out) as tf:
        assert tf.spec is not None and tf.spec.parameters["camera"]["frame"] == "camera-plane"
        last = _guards(tf)[-1]
        pose = next(m.payload for m in tf.iter_messages(topics=[POSE_TOPIC]))
        n_images = sum(1 for _ in tf.iter_messages(topics=[IMAGE_TOPIC]))
    assert pose["tracker"] == "aruco (camera-plane frame: no extrinsics)"
    assert (last.source, last.target) == ("streaming", "failed")
    assert re.search(r"unreadable: video .*half\.avi: cannot read frame \d+ of 31", last.guard)
    assert 0 < n_images == last.values["frames"] < 31


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("camera:7,marker=0.06", r"cannot open camera device 7 \(missing, busy"),
        ("camera:{d}/missing.mp4,marker=0.06", r"video file not found: .*missing\.mp4"),
        ("camera:{d}/junk.avi,marker=0.06", r"cannot open video .*junk\.avi"),
        ("camera:{d}/clip.avi,marker=0.06,calib={d}/small.json",
         r"video frames are 640x480 px but the calibration is for 320x240"),
        ("camera:{d}/clip.avi", r"give the marker size, marker=M"),
    ],
)  # fmt: skip
def test_bad_cameras_are_one_line_errors_and_no_file(
    capsys: pytest.CaptureFixture[str], clip: dict[str, Any], spec: str, match: str
) -> None:
    d = clip["dir"]
    (d / "junk.avi").write_bytes(b"not a video" * 100)
    default_calibration(320, 240).save(d / "small.json")
    out = d / "bad.mcap"
    code, stdout, err = _record(capsys, "--device", spec.format(d=d), "--out", str(out))
    assert code == 2 and stdout == ""
    assert err.count("\n") == 1 and err.startswith("twin record: error: "), err
    assert re.search(match, err), err
    assert not out.exists()


# --------------------------------------------------------------------------- emulated


def _on_path(q: np.ndarray, path: np.ndarray) -> np.ndarray:
    """Distance (M,) of joint vectors q (M, 6) to the piecewise-linear path (N, 6)."""
    a, b = path[:-1], path[1:]
    ab = b - a
    w = np.einsum("mj,nj->mn", q, ab) - np.einsum("nj,nj->n", a, ab)
    s = np.clip(w / np.maximum(np.einsum("nj,nj->n", ab, ab), 1e-300), 0.0, 1.0)
    near = a[None] + s[..., None] * ab[None]
    return np.asarray(np.linalg.norm(q[:, None] - near, axis=-1).min(axis=1))


def test_emulated_dynamic_records_the_simulated_pick_through_the_camera(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "dyn.mcap"  # 3.2 s: one replay (0.5 s hold + 2.76 s), no loop jump
    code, data, err = _record(capsys, "--emulate", "dynamic", "--out", str(out), "--duration",
                              "3.2", "--truth", "--json")  # fmt: skip
    assert code == 0, err
    assert "recording EMULATED dynamic trial" in err and data["synthetic"] is True
    sc = build_scenario()  # deterministic: the same pick the rig simulated
    with TrialFile(out) as tf:
        spec = tf.spec
        assert spec is not None and spec.synthetic and spec.object == "t51-03-aluminum-8020"
        p = spec.parameters
        poses = [m.payload for m in tf.iter_messages(topics=[POSE_TOPIC])]
        truth = [m.payload for m in tf.iter_messages(topics=["/simulated/object_pose"])]
        n_images = sum(1 for _ in tf.iter_messages(topics=[IMAGE_TOPIC]))
        sources = tf.read()
        camera_events = _guards(tf)
    meas, sim = sources["measured"], sources["simulated"]
    assert "sim2d.dynamic.simulate_dynamic_pick" in p["plant"]
    assert p["camera"]["synthetic"] is True and "CameraEmulator" in p["camera"]["renderer"]
    assert set(p["emulators"]) == {"ur", "camera"}
    assert p["scenario"]["outcome"] == sc.sim.outcome == "held"
    src = LoopedPoseSource(sc.poses, p["scenario"]["start_delay_s"], p["scenario"]["loop_period_s"])
    # the camera: every frame tracked (nothing covers the marker), each pose the sim's
    assert camera_events == [] and len(poses) == n_images >= 45  # 30 fps asked, ~29 measured
    err_xy, err_th = [], []
    for q in poses:
        x, y, th = src.pose_at(q["device_time_s"])
        err_xy.append(math.hypot(q["x_m"] - x, q["y_m"] - y))
        err_th.append(abs(q["theta_rad"] - th))
    assert max(err_xy) < EMU_POS_M and max(err_th) < EMU_THETA_RAD
    ys = np.array([q["y_m"] for q in poses])
    assert np.ptp(ys) > 0.2  # the bar was really lifted in view (so the match means something)
    # the UR-10: every reading lies on the joint path of the simulated end-effector
    t, _ = meas.valid("ur.q1")
    qs = np.column_stack([meas.valid(f"ur.q{k}")[1] for k in range(1, 7)])
    assert len(t) > 250 and float(_on_path(qs, sc.path.q).max()) < 1e-9
    early = t < p["scenario"]["start_delay_s"] - 0.1  # held at the start until the delay
    assert np.abs(qs[early] - sc.path.q[0]).max() < 1e-12 and np.any(~early)
    assert np.abs(qs[t > 1.0] - sc.path.q[0]).max() > 0.1
    # --truth: the simulation on the rig's timeline is the simulated source, exactly
    assert p["sim"] == dynamic_sim_contract(seed=0) and p["truth"] is not None
    assert len(truth) > 1000  # every 2 ms
    for q in truth[::50]:
        assert (q["x_m"], q["y_m"], q["theta_rad"]) == src.pose_at(q["device_time_s"])
    ts, ee_x = sim.valid("ee.x")
    scene = np.array([src.scene_time(float(t)) for t in ts])
    np.testing.assert_allclose(ee_x, np.interp(scene, sc.sim.trajectory.t,
                                               sc.sim.trajectory["ee.x"]), atol=1e-6)  # fmt: skip
    assert [e.target for e in sim.events] == [e.target for e in sc.sim.trajectory.events]
    # twin compare: the camera against the truth, then against a re-run of parameters.sim
    from viewer.compare_trial import compare_trial

    own = compare_trial(out)
    assert own.resim is None and own.comparison.reference == "simulated"
    total = own.comparison.total
    assert total is not None and total.pose_rms_m < EMU_POS_M
    assert total.pose_max_m < LATE_FACTOR * EMU_POS_M
    assert abs(own.comparison.offset_s) < 0.03  # a few late frames move the xcorr peak
    rerun = compare_trial(out, resimulate="always")  # the plan, re-simulated from the start
    assert rerun.resim is not None and rerun.resim.derived_from == "parameters.sim"
    c = rerun.comparison
    assert c.alignment == "xcorr" and c.offset_s == pytest.approx(0.5, abs=0.02)  # the hold
    # the re-run against the camera, aligned by cross-correlation (measured 0.5-1 mm RMS;
    # 1.57 mm in a loaded CI run, with late frames); the bar was lifted 0.2 m
    assert c.total is not None and c.total.pose_rms_m < 2 * 1.5e-3
    assert c.total.pose_max_m < LATE_FACTOR * 4e-3


def test_the_dynamic_spec_re_simulates_the_rig_s_run_bit_for_bit() -> None:
    from sim2d.resim_run import run_sim

    sc = build_scenario()
    contract = dynamic_sim_contract(seed=0)
    run = run_sim(contract["command"], [*contract["argv"], "--seed=0"])
    assert run.outcome == sc.sim.outcome == "held"
    for name in ("object.x", "object.y", "object.theta", "ee.x", "ee.y", "ee.theta"):
        np.testing.assert_array_equal(run.trajectory[name], sc.sim.trajectory[name])


def test_an_unplugged_emulated_camera_is_a_gap_and_the_arm_streams_on(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    out = tmp_path / "unplug.mcap"
    code, data, err = _record(capsys, "--emulate", "dynamic", "--out", str(out), "--duration",
                              "2.2", "--unplug", "camera@0.8+0.5", "--json")  # fmt: skip
    assert code == 0, err
    stats = data["session"]["devices"]["camera"]["stats"]
    assert (stats["disconnects"], stats["reconnects"]) == (1, 1)
    with TrialFile(out) as tf:
        events = _guards(tf)
        meas = tf.read()["measured"]
    down, up = events
    assert (down.source, down.target, up.source, up.target) == (
        "streaming", "disconnected", "disconnected", "streaming",
    )  # fmt: skip
    assert down.t == pytest.approx(0.8, abs=0.1) and 0.45 < up.values["gap_s"] < 1.2
    tc, _ = meas.valid("object.x")
    tu, _ = meas.valid("ur.q1")
    inside = (down.t + 0.05, up.t - 0.05)
    assert ((tc > inside[0]) & (tc < inside[1])).sum() == 0
    assert ((tu > inside[0]) & (tu < inside[1])).sum() > 20  # 125 Hz: the arm goes on
    assert (tc > up.t).sum() > 5


def test_the_camera_sees_the_object_slip_in_the_sim() -> None:
    """K = 0.6 breaks eq. 5.2.5: in the sim the bar slips ~25 mm from the rigid grasp."""
    cfg = DynamicRigConfig(h0_scale=0.6, start_delay_s=0.3, hidden=((0.05, 0.2),))
    with contextlib.ExitStack() as stack:
        rig = start_dynamic_rig(stack, config=cfg)
        (_, stream, _), sc = rig.devices[1], rig.twin.scenario
        time.sleep(cfg.start_delay_s + 0.1)  # a slow set-up: the arm must wait for time zero
        held = [h.q_true for h in rig.emulators["ur"].history]
        assert len(held) > 10 and np.abs(np.array(held) - sc.path.q[0]).max() == 0.0
        t0 = time.monotonic_ns()
        rig.twin.align_to_recording(t0)
        end_s = cfg.start_delay_s + sc.sim.duration_s
        poses: list[dict[str, Any]] = []
        image_s, events = [], []
        for r in stream.records(t0_mono_ns=t0, stop=threading.Event()):
            if r.topic == POSE_TOPIC:
                poses.append(r.payload)
            elif r.topic == IMAGE_TOPIC:
                image_s.append(r.device_time_ns / 1e9)
            else:
                assert r.topic == RECORDER_EVENTS_TOPIC
                events.append(r.payload)
            if r.device_time_ns is not None and r.device_time_ns / 1e9 > end_s:
                break
    assert sc.sim.outcome == "slipped" and sc.sim.peak_slip_m > 0.02
    planned = SampledPoseSource.from_dynamic_plan(sc.plan)
    posed = {round(q["device_time_s"] * FPS) for q in poses}
    shown = {round(t * FPS) for t in image_s if t <= end_s}  # the last one may lack its pose
    covered = {k for k in shown if 0.05 <= k / FPS <= 0.2}
    assert covered and posed == shown - covered  # covered frames: counted, no pose
    assert [e["target"] for e in events] == ["no_marker", "tracking"]
    assert events[1]["values"]["frames"] == len(covered)
    slip = []
    for q in poses:
        scene = rig.twin.source.scene_time(q["device_time_s"])
        x, y, _ = sc.poses.pose_at(scene)
        assert math.hypot(q["x_m"] - x, q["y_m"] - y) < EMU_POS_M  # the camera sees the sim
        px, py, _ = planned.pose_at(scene)
        slip.append(math.hypot(q["x_m"] - px, q["y_m"] - py))
    assert max(slip) > 0.015  # ... and so it sees the slip the plan does not have


def test_an_emulated_camera_can_be_unplugged() -> None:
    obj = planar_object("t51-03-aluminum-8020")
    source = TippingPoseSource.for_object(obj, theta_max_rad=0.3)
    cal = fit_camera(source, image_size=(160, 120), outline=obj.polygon.vertices)
    cam = RealtimeCamera(CameraEmulator(source, calibration=cal), fps=50.0)
    cap = cam.open_capture()
    ok, img = cap.read()
    assert ok and img is not None and img.shape == (120, 160, 3)
    t1 = cap.frame_time_s()
    ok, _ = cap.read()
    t2 = cap.frame_time_s()
    assert ok and t1 is not None and t2 is not None
    steps = (t2 - t1) / 0.02  # a later frame of the 50 fps grid (the next, unless late)
    assert steps >= 1 - 1e-9 and steps == pytest.approx(round(steps))
    cam.unplug(0.2)
    assert cap.read() == (False, None)
    with pytest.raises(CameraError, match=r"cannot open the emulated camera \(unplugged\)"):
        cam.open_capture()
    time.sleep(0.25)
    assert cam.open_capture().read()[0]
    cam.close()
    with pytest.raises(CameraError, match=r"unplugged"):
        cam.open_capture()
