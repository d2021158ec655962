"""The camera of ``twin record --emulate pick`` and the pick's ``parameters["sim"]``.

The emulated camera renders the sim2d pick twin's live object pose (a 40 mm
ArUco marker on the box), the frames go through the real camera stream into
``/measured/object_pose``, and ``twin compare`` re-simulates the trial from
the spec's ``parameters["sim"]`` (or, with ``--truth``, compares with the twin's
own ground truth). Bounds are ~3-5x what was measured (docs/recording-devices.md).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hardware.camera import MarkerTracker
from hardware.camera_emulator import CameraEmulator, MarkerSpec, RenderOptions
from hardware.camera_sources import SampledPoseSource
from hardware.session_pick import PickCameraConfig, pick_camera_calibration, pick_sim_contract
from hardware.sim_plants import HISTORY_S, PickTwin, TwinPoseSource, default_pick_scene
from recorder.reader import TrialFile
from sim2d.resim import sim_command
from sim2d.resim_run import run_sim
from twin.cli import main

#: Measured (load 3-6): camera vs the twin at the frame's time 0.03 mm RMS, 0.10 mm max,
#: θ 0.014° RMS, 0.05° max; vs the re-run from the recorded angles 0.05 / 0.12 mm, 0.04°.
CAM_RMS_M, CAM_MAX_M, CAM_THETA_RAD = 1.5e-4, 5e-4, math.radians(0.25)
#: The rig runs in real time on the test machine's cores: when another process holds a
#: core, single frames and motor replies are stamped late (measured with one core kept
#: busy: motor angle vs the twin max 0.011-0.025 rad while its 99th percentile stayed
#: 0.0013-0.0023; camera θ max 0.30°; in clean-clone CI runs (a long pytest process)
#: the re-run's pose RMS reached 0.41 mm, the camera θ's 99th percentile 0.29° and the
#: alignment offset 11 ms). So the bounds are on RMS and percentiles, and the maxima
#: and the offset get LATE_FACTOR more room.
LATE_FACTOR = 4.0
DURATION_S = 4.0


# --------------------------------------------------------------------------- the twin's poses


def test_the_twin_keeps_the_poses_a_late_frame_asks_for() -> None:
    twin = PickTwin(default_pick_scene())
    twin.command(1, "velocity", 0.4, t_s=0.0)  # finger 2 closes on the box and tips it
    steps = []
    for k in range(1, 801):
        twin.advance_to(k * twin.dt_s)
        steps.append(twin.object_pose())
    poses = np.array(steps)
    assert np.ptp(poses[:, 2]) > 0.1  # the box moved: the lookups below mean something
    assert twin.pose_at(0.3) == pytest.approx(tuple(poses[299]), abs=1e-15)  # step 300
    mid = twin.pose_at(0.3005)
    assert mid == pytest.approx(tuple((poses[299] + poses[300]) / 2), abs=1e-12)
    assert twin.time_s == pytest.approx(0.8)  # looking back does not step the twin
    ahead = twin.pose_at(0.9)  # ahead: the twin is advanced to it
    assert twin.time_s == pytest.approx(0.9) and ahead == twin.object_pose()
    twin.advance_to(0.9 + HISTORY_S + 0.1)
    oldest = twin.pose_at(0.0)  # older than the history: the oldest pose kept
    assert oldest == twin.pose_at(twin.time_s - HISTORY_S)
    source = TwinPoseSource(twin, twin.origin_ns + 500_000_000)  # camera clock 0.5 s later
    assert source.pose_at(2.0) == twin.pose_at(2.5)


def test_the_camera_keeps_the_whole_simulated_pick_in_view() -> None:
    """The camera fitted to the plan sees the box throughout sim2d's closed-loop pick
    (``parameters["sim"]`` run as ``twin sim pick``: tip to 74°, lift), and tracks it."""
    contract = pick_sim_contract(seed=0)
    run = run_sim("pick", [*contract["argv"], "--seed=0"])
    assert run.outcome == "held" and run.events[-1].target == "lifted"
    traj = run.trajectory
    scene = default_pick_scene()
    obj = scene.layout.obj
    com = (float(obj.com[0]), float(obj.com[1]))
    marker = MarkerSpec(size_m=0.04, offset=com)
    cal = pick_camera_calibration(scene, marker=marker, config=PickCameraConfig())
    source = SampledPoseSource.from_trajectory(traj)
    assert np.ptp(source.theta) > 1.2 and np.ptp(source.y) > 0.04  # tipped and lifted
    emu = CameraEmulator(
        source, calibration=cal, outline=obj.polygon.vertices, marker=marker,
        options=RenderOptions(noise_std=2.0, blur_px=0.7),
    )  # fmt: skip
    frames = np.arange(0.0, traj.duration_s, 1 / 30)
    assert all(emu.visible(float(t)) for t in frames)  # the whole card, every frame
    tracker = MarkerTracker(marker_size_m=0.04, calibration=cal, marker_id=0, offset=com)
    err_xy, err_th = [], []
    for t in frames[::10]:
        m = tracker.measure(emu.render(float(t)))
        assert m is not None
        x, y, th = source.pose_at(float(t))
        err_xy.append(math.hypot(m.x - x, m.y - y))
        err_th.append(abs(m.theta - th))
    # measured: 0.025 mm RMS, 0.08 mm max, 0.035° (the marker is ~75 px at 0.33 m)
    assert max(err_xy) < 3e-4 and max(err_th) < math.radians(0.15)


# --------------------------------------------------------------------------- recordings


@pytest.fixture(scope="module")
def truth_pick(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """``twin record --emulate pick --truth`` for ~4 s: the camera and the twin's truth."""
    out = tmp_path_factory.mktemp("pickcam") / "pick.mcap"
    buf, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(err):
        code = main(["record", "--emulate", "pick", "--truth", "--out", str(out),
                     "--duration", str(DURATION_S), "--json"])  # fmt: skip
    assert code == 0, err.getvalue()
    assert "the plant's ground truth as the simulated source" in err.getvalue()
    return out, json.loads(buf.getvalue())


def _poses(tf: TrialFile, topic: str) -> np.ndarray:
    t0 = tf.t0_ns
    rows = [
        ((m.publish_time_ns - t0) / 1e9, m.payload["x_m"], m.payload["y_m"], m.payload["theta_rad"])
        for m in tf.iter_messages(topics=[topic])
    ]
    return np.array(rows, dtype=np.float64).reshape(-1, 4)


def test_the_emulated_pick_records_the_camera_and_its_spec(
    truth_pick: tuple[Path, dict[str, Any]],
) -> None:
    path, data = truth_pick
    stats = data["session"]["devices"]["camera"]["stats"]
    assert stats["frames"] > 20 * DURATION_S and stats["no_marker"] == 0  # 30 fps asked
    assert stats["tracked"] >= stats["frames"] - 1  # the last frame may be cut by the stop
    assert {"m1", "m2", "camera", "pick_loop", "twin"} <= set(data["streams"])
    with TrialFile(path) as tf:
        spec = tf.spec
        assert spec is not None and spec.synthetic
        p = spec.parameters
        trackers = {
            m.payload["tracker"] for m in tf.iter_messages(topics=["/measured/object_pose"])
        }
        images = sum(1 for _ in tf.iter_messages(topics=["/measured/camera/image"]))
    assert trackers == {"aruco"} and images == stats["images"] > 0
    assert p["sim"] == pick_sim_contract(seed=0) and p["truth"] is not None
    assert p["camera"]["synthetic"] is True and "TwinPoseSource" in p["camera"]["renderer"]
    assert p["camera"]["marker"]["size_m"] == 0.04 and set(p["emulators"]) == {"m1", "m2", "camera"}
    assert "rendered frames" in spec.notes and spec.notes.startswith("EMULATED DEVICES")
    assert sim_command(spec)[:3] == ("pick", p["sim"]["argv"], "parameters.sim")


def test_the_camera_measures_the_twin_s_pose(truth_pick: tuple[Path, dict[str, Any]]) -> None:
    with TrialFile(truth_pick[0]) as tf:
        cam = _poses(tf, "/measured/object_pose")
        truth = _poses(tf, "/simulated/object_pose")
        sources = tf.read()
    meas, sim = sources["measured"], sources["simulated"]
    assert np.ptp(cam[:, 3]) > 0.2  # the box tipped in view (Fig. 4.8's tip_1)
    inside = cam[:, 0] < truth[-1, 0]
    c = cam[inside]
    x, y, th = (np.interp(c[:, 0], truth[:, 0], truth[:, k]) for k in (1, 2, 3))
    e = np.hypot(c[:, 1] - x, c[:, 2] - y)
    assert np.sqrt(np.mean(e**2)) < CAM_RMS_M and np.percentile(e, 95) < CAM_MAX_M
    assert e.max() < LATE_FACTOR * CAM_MAX_M
    e_th = np.abs(c[:, 3] - th)  # ~120 frames: a late one is the 99th percentile
    assert np.sqrt(np.mean(e_th**2)) < CAM_THETA_RAD and e_th.max() < LATE_FACTOR * CAM_THETA_RAD
    # the truth's motors are what the wire reported, to the 12-bit encoder (2π/4096 =
    # 0.0015 rad) and the reply's latency
    for m in ("m1", "m2"):
        tm, am = meas.valid(f"{m}.angle")
        ts, at = sim.valid(f"{m}.angle")
        sel = (tm > ts[0]) & (tm < ts[-1])
        err = np.abs(am[sel] - np.interp(tm[sel], ts, at))
        assert np.percentile(err, 99) < 0.005 and err.max() < LATE_FACTOR * 0.01


def test_twin_compare_takes_the_truth_or_re_simulates(
    cli: Any, truth_pick: tuple[Path, dict[str, Any]]
) -> None:
    path = str(truth_pick[0])
    code, own, err = cli("compare", path, "--json")  # the file's simulated source: the truth
    assert code == 0, err
    assert (own["reference"], own["resimulation"]) == ("simulated", None)
    assert own["pose_rms_m"] < CAM_RMS_M and own["pose_max_m"] < LATE_FACTOR * CAM_MAX_M
    assert own["angle_max_rad"] < LATE_FACTOR * CAM_THETA_RAD and abs(own["offset_s"]) < 0.03
    code, rerun, err = cli("compare", path, "--resimulate", "--json")
    assert code == 0, err
    assert rerun["reference"] == "simulated (re-run)" and rerun["alignment"] == "replay"
    assert rerun["resimulation"]["derived_from"] == "parameters.sim"
    assert rerun["replayed"] == "measured m1/m2 angles"
    assert rerun["pose_rms_m"] < 8e-4 and rerun["pose_max_m"] < 3e-3
    assert rerun["angle_rms_rad"] < 0.01 and rerun["samples"] > 1000
    assert rerun["events"][0]["name"] == "regrasp_ccw->tip_1"


def test_without_truth_twin_compare_re_simulates_the_camera_trial(cli: Any, tmp_path: Path) -> None:
    out = tmp_path / "pick.mcap"
    code, data, err = cli("record", "--emulate", "pick", "--out", str(out), "--duration", "1.5",
                          "--json")  # fmt: skip
    assert code == 0, err
    assert "twin" not in data["streams"] and data["session"]["twin"]["recorded"] is False
    with TrialFile(out) as tf:
        sources = tf.read()
        assert tf.spec is not None and tf.spec.parameters["truth"] is None
    assert "simulated" not in sources or len(sources["simulated"]) == 0
    code, c, err = cli("compare", str(out), "--json")
    assert code == 0, err
    assert c["reference"] == "simulated (re-run)" and c["alignment"] == "replay"
    assert c["resimulation"]["derived_from"] == "parameters.sim"
    assert c["samples"] > 500 and c["pose_max_m"] < 3e-3  # the camera's poses are compared


def test_without_the_camera_the_pick_records_the_motors_only(cli: Any, tmp_path: Path) -> None:
    out = tmp_path / "motors.mcap"
    code, data, err = cli("record", "--emulate", "pick", "--no-camera", "--out", str(out),
                          "--duration", "0.6", "--json")  # fmt: skip
    assert code == 0, err
    assert "camera" not in data["session"]["devices"] and "camera" not in data["streams"]
    with TrialFile(out) as tf:
        assert tf.spec is not None and "camera" not in tf.spec.parameters
        assert "rendered frames" not in tf.spec.notes
        assert not list(tf.iter_messages(topics=["/measured/object_pose"]))
