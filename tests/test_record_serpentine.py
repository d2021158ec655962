"""``twin record --emulate serpentine``: the sim2d chain twin behind the IQ motor and the IR
board, the Fig. 6.9 grasp machine in the loop (thesis §6.2.3-6.2.4).

The recording goes over real pseudo-terminals through the real drivers; the file holds
what the drivers read (``measured``) and the twin's ground truth (``simulated``).
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hardware.iq_driver import IqMotor
from hardware.iq_pipeline import IqSample
from hardware.ir_emulator import IRBoardEmulator
from hardware.ir_samples import IRSample
from hardware.ir_sources import ClockedForceSource
from hardware.serpentine_loop import SerpentineLoop
from hardware.serpentine_plant import SerpentineScene, SerpentineTwin
from hardware.session import open_session
from recorder.reader import TrialFile
from sim2d.serpentine import ChainGeometry, ChainResult, simulate_grasp
from twin.fsm import Event
from twin.serpentine_fsm import SerpentineGraspController
from twin.trial import Trajectory

#: Fig. 6.9's edges (plus S0 of twin.serpentine_fsm).
EDGES = {
    ("close", "update", "A0"),
    ("update", "halt", "A1"),
    ("update", "close", "B0"),
    ("update", "update", "A0"),
    ("close", "stall", "S0"),
}
#: The emulated rig's default cylinder (hardware.serpentine_plant.SerpentineScene).
SCENE = SerpentineScene()


@pytest.fixture(scope="module")
def offline() -> ChainResult:
    """sim2d's own grasp of the emulated rig's scene: no wire, no threads, no clock."""
    return simulate_grasp(SCENE.cylinders(ChainGeometry()))


def _guards(events: Any) -> list[str]:
    return [e.guard for e in events]


def test_the_default_scene_takes_every_edge_of_fig_6_9(offline: ChainResult) -> None:
    """The rig's default object is chosen so a recording shows the whole machine: A0
    (close -> update), B0 (update -> close) and a halt by A1 (docs/recording-devices.md)."""
    assert offline.final_state == "halt" and offline.outcome == "held"
    edges = {(e.source, e.target, e.guard) for e in offline.events}
    assert {("close", "update", "A0"), ("update", "close", "B0"), ("update", "halt", "A1")} <= edges
    assert edges <= EDGES
    # every A0 is one lock release of the chain (the detector counts each unlock once)
    assert len(offline.unlocks) == _guards(offline.events).count("A0") >= 2


# --------------------------------------------------------------------------- the plant alone


def test_the_twin_follows_velocity_angle_and_brake_commands() -> None:
    twin = SerpentineTwin()
    m1 = twin.motor_plant()
    m1.command("velocity", 0.5, t_s=0.0)
    s = m1.state(0.6)
    # sim2d's servo: the set point ramps up over 0.2 s, then 0.5 rad/s: 0.05 + 0.5 · 0.4
    assert s.angle_rad == pytest.approx(0.25, abs=0.01)
    assert s.velocity_rad_s == pytest.approx(0.5, abs=0.03)
    assert 0 <= s.torque_nm < 0.05  # the free chain: hinge friction only
    assert s.current_a == pytest.approx(s.torque_nm / 0.3)
    m1.command("velocity", 0.25, t_s=0.6)  # half the servo's rate: every other step closes
    assert m1.state(0.8).angle_rad - s.angle_rad == pytest.approx(0.05, abs=0.004)
    m1.command("angle", 0.35, t_s=0.8)
    a = m1.state(1.05).angle_rad
    # the set point stops at 0.35 rad; the tendon cannot push, so the chain coasts past it
    # on its momentum until the hinge friction stops it (the twin's "hold", as in sim2d)
    assert 0.35 < a < 0.40
    assert m1.state(1.05).velocity_rad_s == pytest.approx(0.0, abs=0.01)
    m1.command("brake", None, t_s=1.05)
    assert m1.state(1.2).angle_rad == pytest.approx(a, abs=0.002)
    with pytest.raises(ValueError, match=r"a velocity command needs a finite value"):
        m1.command("velocity", float("nan"), t_s=1.3)
    with pytest.raises(ValueError, match=r"mode must be one of"):
        m1.command("spin", 1.0, t_s=1.3)


def test_the_autopilot_twin_is_sim2d_s_grasp_one_step_late(offline: ChainResult) -> None:
    twin = SerpentineTwin(autopilot=True, regrasp_s=60.0)
    assert twin.specs == SCENE.cylinders(twin.geometry)
    end = offline.events[-1].t
    twin.advance_to(end - 0.01)
    pilot = twin.pilot
    assert pilot is not None and not pilot.done  # not before sim2d's end ...
    twin.advance_to(end + 0.01)
    assert pilot.state == offline.final_state == "halt"  # ... and by then
    ours = [(e.source, e.target, e.guard) for e in pilot.events]
    assert ours == [(e.source, e.target, e.guard) for e in offline.events]
    # the twin starts with one settling step (hold): everything happens 1 ms later, give or
    # take the step on which the 50 ms torque average crosses a guard (that extra step leaves
    # the physics equal only to ~1e-9 N·m, not bit for bit)
    for a, b in zip(pilot.events, offline.events, strict=True):
        assert abs(a.t - (b.t + twin.dt_s)) <= twin.dt_s + 1e-9, (a, b)
        assert a.values.get("n_c") == b.values.get("n_c")
        assert a.values.get("tau", 0.0) == pytest.approx(b.values.get("tau", 0.0), abs=0.01)


def test_a_clocked_source_keeps_the_emulator_s_time() -> None:
    seen: list[float] = []

    def fn(t_mono: float) -> list[float]:
        seen.append(t_mono)
        return [-1.0, 2.0]

    src = ClockedForceSource(fn, 2)
    src.align(100.0)
    assert src.forces_at(0.25) == (0.0, 2.0)  # clipped at 0
    assert seen == [100.25]
    with pytest.raises(ValueError, match=r"need at least one link"):
        ClockedForceSource(fn, 0)


def test_the_board_emulator_aligns_a_clocked_source_when_it_starts() -> None:
    src = ClockedForceSource(lambda t: [1.0], 1)
    with IRBoardEmulator(src, boot_delay_s=0.01) as em:
        assert src.forces_at(0.0) == (1.0,)
        assert src._t0 == em.t0_monotonic


# --------------------------------------------------------------------------- the loop alone


class _Motor:
    """Stands in for an IqMotor: records the commands."""

    def __init__(self) -> None:
        self.sent: list[tuple[str, float | None]] = []

    def command(self, mode: str, value: float | None = None) -> bool:
        self.sent.append((mode, value))
        return True


def _stream(n_drops: int, dt: float = 0.005) -> list[tuple[float, float, float]]:
    """(t, angle, torque) shaped like Fig. 6.11: ramps to 0.25 N·m, drops to 0.05 at each
    unlock, then rises to 0.45 N·m; the motor turns at 0.5 rad/s."""
    out = []
    t = 0.0
    for _ in range(n_drops):
        for k in range(60):
            out.append((t, 0.5 * t, 0.05 + 0.2 * k / 59))
            t += dt
    for k in range(200):
        out.append((t, 0.5 * t, min(0.45, 0.05 + 0.4 * k / 60)))
        t += dt
    return out


def _sample(k: int, t0: int, t: float, angle: float, tau: float) -> IqSample:
    ns = t0 + round(t * 1e9)
    return IqSample("m1", k, ns, ns, t, angle, 0.5, tau, tau / 0.3, True)


def _drain(loop: SerpentineLoop) -> list[Any]:
    loop.stop()
    return list(loop.records())


def test_the_loop_closes_halts_and_holds_across_a_pause() -> None:
    ctrl = SerpentineGraspController.for_object(0.060, 0.3)  # R 60 mm, μ 0.3: three drops
    loop = SerpentineLoop(ctrl)
    motor = _Motor()
    t0 = 10_000_000_000
    loop.bind({"m1": motor}, t0_mono_ns=t0)
    shift = 0.0
    for k, (t, angle, tau) in enumerate(_stream(3)):
        if k == 100:  # m1 goes silent for 0.3 s while closing
            loop.process(None, t0 + round((t + 0.3) * 1e9))
            shift = 0.35
        s = _sample(k, t0, t + shift, angle, tau)
        loop.feed_links(IRSample(s.host_time_ns, 0, k, 1, (150,) * 5, (0.0, 0.5, 0.0, 0.0, 0.0)))
        loop.process(s, s.host_time_ns)
    assert ctrl.state == "halt" and ctrl.n_c == 3
    records = _drain(loop)
    events = [Event(**r.payload) for r in records if r.topic == "/measured/events"]
    assert [e.guard for e in events] == ["A0", "B0", "A0", "B0", "A0", "A1"]
    paused = [r.payload for r in records if r.topic == "/recorder/events"]
    assert [(p["source"], p["target"]) for p in paused] == [
        ("running", "paused"),
        ("paused", "running"),
    ]
    assert "no sample from m1 for 0.25 s" in paused[0]["guard"]
    # close, held during the silence, closing again when m1 came back, held at the halt
    assert [m for m, _ in motor.sent] == ["velocity", "angle", "velocity", "angle"]
    assert motor.sent[0] == ("velocity", 0.5)
    halt_angle = motor.sent[-1][1]
    assert halt_angle == pytest.approx(0.5 * (events[-1].t - 0.35), abs=1e-6)
    assert ctrl.link_contacts[0].link == 1  # link 2's force, from the board's samples
    assert loop.steps_without_forces == 0


# --------------------------------------------------------------------------- the recording


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    out = tmp_path_factory.mktemp("serp") / "serp.mcap"
    proc = subprocess.run(
        [sys.executable, "-m", "twin", "record", "--emulate", "serpentine", "--out", str(out),
         "--duration", "6", "--json"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "recording EMULATED serpentine trial" in proc.stderr
    assert "serpentine state machine in the loop" in proc.stderr
    return out, json.loads(proc.stdout)


def _read(path: Path) -> tuple[Any, dict[Any, Trajectory]]:
    with TrialFile(path) as tf:
        return tf.spec, tf.read()


def test_the_emulated_grasp_is_labelled_and_holds_both_sources(
    recording: tuple[Path, dict[str, Any]],
) -> None:
    path, data = recording
    spec, tr = _read(path)
    assert spec.synthetic and spec.name == "emulated-serpentine" and spec.task == "serpentine"
    assert spec.notes.startswith("EMULATED DEVICES")
    assert "SerpentineTwin" in spec.parameters["plant"] and spec.parameters["fsm"] == "serpentine"
    assert (
        spec.object.startswith(SCENE.object_name)
        and spec.mu == SCENE.cylinders(ChainGeometry())[0].mu
    )
    assert data["synthetic"] is True and data["session"]["fsm"]["machine"] == "serpentine"
    streams = data["streams"]
    assert {"m1", "force_board", "serpentine_loop", "twin"} <= set(streams)
    assert all(s["dropped"] == 0 for s in streams.values())
    assert {"m1.torque", "link3.force", "link3.force_raw"} <= set(tr["measured"].names)
    assert {"m1.torque", "link3.force", "link3.locked", "object.x"} <= set(tr["simulated"].names)


def _unlocks(sim: Trajectory) -> list[tuple[float, int]]:
    """(t s, hinge) where the twin released a lock (``link<k>.locked`` 1 → 0), in time order."""
    out = []
    for k in range(2, 6):
        t, lk = sim.valid(f"link{k}.locked")
        out += [(float(t[i + 1]), k) for i in np.flatnonzero((lk[:-1] == 1) & (lk[1:] == 0))]
    return sorted(out)


def test_the_machine_s_events_follow_fig_6_9_and_the_twin_s_unlocks(
    recording: tuple[Path, dict[str, Any]], offline: ChainResult
) -> None:
    path, data = recording
    _, tr = _read(path)
    meas, sim = tr["measured"], tr["simulated"]
    events = meas.events
    assert [(e.source, e.target, e.guard) for e in events if (e.source, e.target, e.guard)
            not in EDGES] == []  # fmt: skip
    assert [e.t for e in events] == sorted(e.t for e in events)
    assert (events[0].source, events[0].guard) == ("close", "A0")
    assert events[-1].target in ("halt", "stall")  # §6.2.4: the grasp ends at the torque
    assert data["session"]["fsm"]["done"] is True
    # the twin's chain releases the locks sim2d's offline run does, in the same order and
    # as far apart (the wire only delays the start: the closing command comes over it)
    found = _unlocks(sim)
    assert [k for _, k in found] == [u.hinge for u in offline.unlocks]
    unlocks = [t for t, _ in found]
    t_close = float(meas.valid("m1.velocity_setpoint")[0][0])  # the close command sent
    assert unlocks[0] - t_close == pytest.approx(offline.unlocks[0].t, abs=0.1)
    assert np.diff(unlocks) == pytest.approx(np.diff([u.t for u in offline.unlocks]), abs=0.02)
    # every A0 follows one of the twin's unlocks (torque drop after the release, <= 0.15 s)
    a0 = [e.t for e in events if e.guard == "A0"]
    assert all(any(0 < t - u <= 0.15 for u in unlocks) for t in a0), (a0, unlocks)
    # and every unlock the machine could see (m1 replies around it) is counted
    tm, _ = meas.valid("m1.torque")
    for u in unlocks:
        near = tm[(tm > u - 0.1) & (tm < u + 0.1)]
        if len(near) > 1 and np.diff(near).max() < 0.03 and near[0] < u - 0.08:
            assert any(0 < t - u <= 0.15 for t in a0), (u, a0)
    if _guards(events) == _guards(offline.events):  # as sim2d's grasp, over the wire
        assert events[-1].values["tau"] >= 0.35
        assert events[-1].values["n_c"] == offline.events[-1].values["n_c"]
        assert events[-1].t - t_close == pytest.approx(offline.events[-1].t, abs=0.15)
    else:  # an unlock hidden by a stall of this loaded host: S0 after 1 s at the limit
        assert events[-1].values["t_at_limit"] >= 1.0
    _, sp = meas.valid("m1.velocity_setpoint")
    assert sp[0] == 0.5
    t_hold, hold = meas.valid("m1.angle_setpoint")
    assert t_hold[-1] == pytest.approx(events[-1].t, abs=0.01)
    ta, ang = meas.valid("m1.angle")
    assert hold[-1] == pytest.approx(np.interp(t_hold[-1], ta, ang), abs=0.01)


def test_the_board_reads_the_twin_s_forces_through_the_calibration(
    recording: tuple[Path, dict[str, Any]], offline: ChainResult
) -> None:
    _, tr = _read(recording[0])
    meas, sim = tr["measured"], tr["simulated"]
    for k in range(1, 6):
        tm, fm = meas.valid(f"link{k}.force")
        ts, fs = sim.valid(f"link{k}.force")
        assert len(tm) > 150 * 5.5  # 200 frames/s
        err = np.abs(fm - np.interp(tm, ts, np.minimum(fs, 3.0)))  # 3 N saturation, §6.2.2
        # measured (this machine): median <= 0.002 N, 90th percentile <= 0.013 N
        assert np.median(err) < 0.01 and np.percentile(err, 90) < 0.05, k
        assert fm.max() <= 3.0
    # links that never touch the object (offline: the proximal ones, before the first
    # contact) read the 150 counts of no load plus the emulator's 2 counts of noise
    idle = [k for k in range(1, 6) if offline.trajectory[f"link{k}.force"].max() == 0.0]
    assert idle
    for k in idle:
        tm, raw = meas.valid(f"link{k}.force_raw")
        _, raw_sim = sim.valid(f"link{k}.force_raw")
        assert np.all(raw_sim == 150.0) and raw.std() == pytest.approx(2.0, rel=0.25), k
    # the pads press far harder than the sensors can tell during the snaps
    assert max(float(sim.valid(f"link{k}.force")[1].max()) for k in range(2, 6)) > 5.0


def test_the_motor_torque_rises_when_the_links_lock(
    recording: tuple[Path, dict[str, Any]], offline: ChainResult
) -> None:
    _, tr = _read(recording[0])
    meas, sim = tr["measured"], tr["simulated"]
    tm, tau = meas.valid("m1.torque")
    touches = []
    for k in range(1, 6):
        ts, fs = sim.valid(f"link{k}.force")
        if (fs > 0.2).any():
            touches.append(float(ts[np.argmax(fs > 0.2)]))
    first_touch = min(touches)  # the first link's press: offline's first contact
    free = tau[(tm > 0.4) & (tm < first_touch - 0.05)]
    assert len(free) > 50 and np.median(free) < 0.05  # closing freely: friction only
    end = meas.events[-1].t
    # the chain wrapped: the tendon loads the motor up to A1's (or S0's) 0.35 N·m. The
    # torque climbs from ~0.01 within 0.15 s before the halt, and a loaded machine gaps
    # the IQ replies by up to ~0.15 s (CI runs left 2 readings in the last 0.05 s, and
    # last three readings of 0.19, 0.17, 0.48 around a 65 ms gap): the highest of the
    # readings in the last 0.2 s (each ±20 %, §4.2.1) reaches the level
    last = tau[(tm > end - 0.2) & (tm <= end)]
    assert len(last) >= 3 and last.max() > 0.3
    t_close = float(meas.valid("m1.velocity_setpoint")[0][0])
    assert first_touch - t_close == pytest.approx(offline.contacts[0].t, abs=0.1)
    # the locks and pawls that hold at the end are sim2d's
    held = [float(sim.valid(f"link{k}.locked")[1][-1]) for k in range(1, 6)]
    assert held == [float(offline.trajectory[f"link{k}.locked"][-1]) for k in range(1, 6)]
    # the wire adds ±20 % uniform reading error (§4.2.1), nothing else: compared over the
    # hold, where the squeeze is steady (before the halt the torque climbs ~0.3 N·m within
    # 0.3 s, and the few ms a reply takes would bias the ratio by several %)
    ts, tau_sim = sim.valid("m1.torque")
    sel = (tm > end + 0.1) & (tm < end + 1.1)
    assert sel.sum() > 100
    ratio = tau[sel].mean() / np.interp(tm[sel], ts, tau_sim).mean()
    assert ratio == pytest.approx(1.0, abs=0.05)


# --------------------------------------------------------------------------- real devices


def test_fsm_serpentine_runs_the_machine_on_devices(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``--device iq:PORT --device ir:PORT --fsm serpentine``: the measured path, against the
    emulators started on their own (one twin behind both, as `twin emulate iq|ir --scenario
    serpentine` run them, sharing the chain): labelled a measurement, the machine in the
    loop over the wire, the grasp ending as sim2d's offline run of the same scene."""
    from hardware.iq_emulator import emulate
    from twin.cli import main

    twin = SerpentineTwin()
    offline = simulate_grasp(twin.specs)  # the machine of --object's R_O and μ, no wire
    end = offline.events[-1]
    plant = twin.motor_plant()
    iq = emulate({"m1": plant}, link_dir=tmp_path, seed=1)["m1"]
    plant.align(iq.clock_origin_ns)
    board = IRBoardEmulator(
        twin.force_source(), calibrations=twin.calibration, boot_delay_s=0.05,
        noise_counts=2.0, link=tmp_path / "ir",
    )  # fmt: skip
    out = tmp_path / "dev.mcap"
    try:
        board.start()
        twin.start()
        code = main(["record", "--device", f"iq:{iq.port}", "--device", f"ir:{board.port}",
                     "--fsm", "serpentine", "--object", SCENE.object_name, "--rate", "500",
                     "--duration", f"{end.t + 1.8:.2f}", "--out", str(out), "--json"])  # fmt: skip
        # (1.8 s: room for S0, 1 s at the limit, when a loaded host hides an unlock)
        cap = capsys.readouterr()
    finally:
        board.stop()
        iq.close()
        twin.close()
    assert code == 0, cap.err
    assert "recording MEASURED serpentine trial" in cap.err
    assert "serpentine state machine in the loop" in cap.err
    data = json.loads(cap.out)
    fsm = data["session"]["fsm"]
    assert data["synthetic"] is False and fsm["machine"] == "serpentine"
    spec, tr = _read(out)
    p = spec.parameters
    assert not spec.synthetic and spec.name == "measured-serpentine" and spec.task == "serpentine"
    assert (spec.object, spec.mu, p["fsm"], p["mu_given"]) == (SCENE.object_name, 0.4,
                                                                "serpentine", False)  # fmt: skip
    # the coffee package (Table 6.2): R_O 50 mm, μ 0.4, n_f = α_nf/α_i (eqs. 6.1.1-6.1.4)
    assert p["radius_m"] == 0.05 and p["n_f"] == pytest.approx(1.545, abs=1e-3)
    meas = tr["measured"]
    assert "simulated" not in tr or len(tr["simulated"]) == 0  # a measurement: no twin in it
    events = meas.events
    assert [(e.source, e.target, e.guard) for e in events if (e.source, e.target, e.guard)
            not in EDGES] == []  # fmt: skip
    assert (events[0].source, events[0].guard) == ("close", "A0") and fsm["done"] is True
    if [e.guard for e in events] == [e.guard for e in offline.events]:
        assert events[-1].t == pytest.approx(end.t, abs=0.3)  # measured: 4.26 s vs 4.27 s
    else:  # an unlock hidden by a stall of this loaded host: S0 after 1 s at the limit
        assert events[-1].guard == "S0"
    assert fsm["steps_without_forces"] < 0.1 * fsm["steps"]  # the board fed the machine
    _, sp = meas.valid("m1.velocity_setpoint")
    assert sp[0] == 0.5  # close: ctrl_velocity at the closing rate, over the wire
    forces = [meas.valid(f"link{k}.force")[1] for k in range(1, 6)]
    assert min(len(f) for f in forces) > 500 and max(float(f.max()) for f in forces) > 1.0


# --------------------------------------------------------------------------- other entries


def test_without_the_machine_the_motor_just_closes() -> None:
    session = open_session(emulate="serpentine", fsm="none")
    try:
        assert session.loop is None
        assert session.spec.parameters["start_commands"] == [["m1", "velocity", 0.5]]
        assert session.spec.parameters["fsm"] is None
        assert session.twin.mode == "coast"
        streams = session.start(t0_mono_ns=time.monotonic_ns())
        assert "twin" in [s.name for s in streams]
        deadline = time.monotonic() + 2.0
        while session.twin.mode != "velocity" and time.monotonic() < deadline:
            time.sleep(0.01)
        assert session.twin.mode == "velocity"  # the start command came over the wire
    finally:
        session.close()


def test_twin_emulate_iq_serpentine_follows_the_commands() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "hardware.cli_iq", "--scenario", "serpentine", "--duration", "8"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        line = json.loads(proc.stdout.readline())
        assert line["scenario"] == "serpentine" and SCENE.object_name in line["object"]
        with IqMotor(line["ptys"]["m1"], name="m1", rate_hz=200) as m1:
            first = m1.request("multi_turn_angle_control.obs_angular_displacement")
            m1.set_velocity(0.5)
            time.sleep(0.5)
            later = m1.request("multi_turn_angle_control.obs_angular_displacement")
        assert isinstance(first, float) and isinstance(later, float)
        assert 0.1 < later - first < 0.3  # 0.5 rad/s after the servo's 0.2 s soft start
    finally:
        proc.terminate()
        proc.communicate(timeout=10)


def test_twin_emulate_ir_serpentine_runs_its_own_grasp(cli: Any) -> None:
    code, data, err = cli("emulate", "ir", "--scenario", "serpentine", "--duration", "0.5",
                          "--boot-delay", "0.05", "--json")  # fmt: skip
    assert code == 0, err
    assert data["scenario"] == "serpentine" and data["twin"]["grasps"] == 1
    assert data["twin"]["time_s"] >= 0.45 and data["stats"]["frames"] > 50
    assert SCENE.object_name in err  # the port line names the twin's object
    for argv, match in (
        (["--scenario", "serpentine", "--source", "ramp"], "drop --source"),
        (["--object", "t62-01-coffee-package"], "--object applies only to --scenario"),
        (["--scenario", "serpentine", "--object", "t41-13-milk-carton"], "is not round"),
    ):
        code, _, err = cli("emulate", "ir", *argv, "--duration", "0.2")
        assert code == 2 and err.count("\n") == 1 and match in err, err
