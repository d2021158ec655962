"""The IQ motor path end to end: driver <-> real pty <-> emulator <-> plant.

No hardware here: every test talks IQUART over a pseudo-terminal to
``hardware.iq_emulator``, and the emulator itself is checked against the
official ``iqmotion`` client library.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial

from hardware import iquart as iq
from hardware.iq_driver import IqEvent, IqMotor, IqSample
from hardware.iq_emulator import Faults, IqEmulator, SensorNoise, TruthRecord
from hardware.iq_pipeline import PollPipeline
from hardware.iq_plant import DcMotorParams, DcMotorPlant, PlantError, scenario_plants
from hardware.serial_port import PortError, latency_timer_ms, set_latency_timer_ms

KEYS = {
    "time": iq.entry("system_control.time").key,
    "angle": iq.entry("obs_angular_displacement").key,
    "velocity": iq.entry("obs_angular_velocity").key,
    "torque": iq.entry("est_motor_torque").key,
    "current": iq.entry("est_motor_amps").key,
}
ATTR = {
    "time": "device_time_s",
    "angle": "angle_rad",
    "velocity": "velocity_rad_s",
    "torque": "torque_nm",
    "current": "current_a",
}


def collect(motor: IqMotor, n: int, *, limit_s: float = 5.0) -> list[IqSample]:
    out: list[IqSample] = []
    t_end = time.monotonic() + limit_s
    for s in motor.samples(timeout_s=limit_s):
        out.append(s)
        if len(out) >= n or time.monotonic() > t_end:
            break
    return out


def is_subsequence(small: list[float], big: list[float]) -> bool:
    it = iter(big)
    return all(any(x == y for y in it) for x in small)


@pytest.fixture
def emulator() -> Iterator[IqEmulator]:
    with IqEmulator(DcMotorPlant(), seed=1) as em:
        yield em


# --- streaming, commands, ground truth -------------------------------------------------------


def test_samples_follow_angle_commands(emulator: IqEmulator) -> None:
    with IqMotor(emulator.port, name="m1", reply_timeout_s=1.0) as motor:
        assert motor.set_angle(1.0)
        samples = []
        for s in motor.samples(timeout_s=3.0):
            samples.append(s)
            if s.angle_rad is not None and abs(s.angle_rad - 1.0) < 2e-3 and len(samples) > 50:
                break
        assert samples and abs(samples[-1].angle_rad - 1.0) < 2e-3  # type: ignore[operator]
        dev = [s.device_time_s for s in samples]
        host = [s.host_time_ns for s in samples]
        assert all(b > a for a, b in itertools.pairwise(dev))  # type: ignore[operator]
        assert all(b >= a for a, b in itertools.pairwise(host))
        assert all(s.sent_ns <= s.host_time_ns and s.complete for s in samples)
        assert [s.seq for s in samples] == list(
            range(samples[0].seq, samples[0].seq + len(samples))
        )
        # the move needed torque, within the 0.5 N·m limit and the ±20 % sensor error
        peak = max(abs(s.torque_nm or 0.0) for s in samples)
        assert 0.05 < peak <= 0.5 * 1.2 + 1e-6
        assert motor.request("multi_turn_angle_control.ctrl_mode") == iq.CTRL_MODES["angle"]
        assert motor.request("multi_turn_angle_control.angle_Kp") == pytest.approx(20.0)
        motor.set_velocity(3.0)
        time.sleep(0.3)
        assert motor.latest is not None
        v = motor.latest.velocity_rad_s
        # velocity mode, P + back-EMF feed-forward: k_t (k_t + Kv)(ω* − ω)/R = b ω
        p = DcMotorParams()
        c = p.kt_nm_per_a * (p.kt_nm_per_a + p.velocity_kp_v_per_rad_s) / p.resistance_ohm
        assert v == pytest.approx(3.0 * c / (c + p.viscous_nms), rel=1e-3)
    assert emulator.plant.mode == "velocity"  # type: ignore[attr-defined]


def test_delivered_values_equal_emulator_ground_truth(emulator: IqEmulator) -> None:
    with IqMotor(emulator.port, reply_timeout_s=1.0) as motor:
        motor.set_volts(2.0)
        samples = collect(motor, 300)
    truth = emulator.truth()
    for name, key in KEYS.items():
        sent = [r.value for r in truth if r.key == key]
        got = [getattr(s, ATTR[name]) for s in samples]
        assert got == sent[: len(got)], name  # exact float32 values, none lost, none added


def test_corrupted_truncated_and_dropped_frames_never_deliver_a_bad_value() -> None:
    faults = Faults(
        corrupt_rate=0.05,
        truncate_rate=0.03,
        drop_rate=0.02,
        upstream_corrupt_rate=0.003,
        jitter_s=20e-6,
    )
    with IqEmulator(DcMotorPlant(), faults=faults, seed=7) as em:
        with IqMotor(em.port, window=10, reply_timeout_s=0.5) as motor:
            motor.set_velocity(5.0)
            samples = collect(motor, 1500, limit_s=8.0)
            stats = motor.stats
            est = em.stats
        truth = em.truth()
    assert est.corrupted > 100 and est.truncated > 50 and est.dropped_requests > 20
    assert est.crc_errors > 5  # requests hit by upstream noise, dropped by the module
    assert stats.crc_errors + stats.bad_length + stats.resyncs > 100
    assert stats.partial_samples > 0 and len(samples) == 1500
    # resync within one frame: each damaged reply or request costs exactly that one answer
    # (up to the requests still in flight when the counters were read), never its neighbours
    never_parsed = stats.requests - est.requests - est.dropped_requests
    damaged = est.corrupted + est.truncated + est.dropped_requests + never_parsed
    assert abs(damaged - stats.lost_replies) <= 2 * 10
    for name, key in KEYS.items():
        intact = [r.value for r in truth if r.key == key and r.intact]
        got = [v for s in samples if (v := getattr(s, ATTR[name])) is not None]
        assert got and is_subsequence(got, intact), name  # type: ignore[arg-type]
    partial = [s for s in samples if not s.complete]
    assert all(any(getattr(s, a) is None for a in ATTR.values()) for s in partial)


def test_silence_is_an_event_and_polling_resumes() -> None:
    with IqEmulator(DcMotorPlant(), faults=Faults(drop_rate=1.0)) as em:
        with IqMotor(em.port, reply_timeout_s=0.01, silent_after_s=0.1) as motor:
            time.sleep(0.3)
            assert [e.kind for e in motor.events] == ["connected", "silent"]
            assert motor.stats.lost_replies > 0 and motor.stats.samples == 0
            em.set_faults(Faults())
            assert len(collect(motor, 10, limit_s=2.0)) == 10
            assert motor.events[-1].kind == "resumed"


def test_rate_limit_and_callbacks(emulator: IqEmulator) -> None:
    got: list[IqSample] = []
    with IqMotor(emulator.port, rate_hz=200.0, queue_size=0, on_sample=got.append) as motor:
        time.sleep(0.5)
        with pytest.raises(iq.IquartError, match="queue_size=0"):
            next(motor.stream())
        n = len(got)
    assert 10 < n <= 200 * 0.5 + 3  # never faster than asked (it may be slower on a busy box)


def test_callback_errors_are_events_not_crashes(emulator: IqEmulator) -> None:
    def boom(sample: IqSample) -> None:
        raise RuntimeError("consumer bug")

    with IqMotor(emulator.port, on_sample=boom) as motor:
        assert len(collect(motor, 5)) == 5
        kinds = {e.kind for e in motor.events}
    assert "callback_error" in kinds


def test_pipeline_matching_rules_without_io() -> None:
    ms = 1_000_000
    pipe = PollPipeline(
        name="m2",
        module_id=0,
        poll=("angle", "torque"),
        window=4,
        rate_hz=None,
        reply_timeout_ns=10 * ms,
    )
    a, t = pipe.entries
    sent = iq.parse_frames(pipe.frames(0))
    assert [m.key for m in sent] == [a.key, t.key, a.key, t.key]
    assert all(m.access == iq.GET for m in sent) and pipe.frames(0) == b""  # window full
    assert pipe.feed(iq.reply_frame(t, 0.2, module_id=1), 1) == []  # another module
    assert pipe.feed(iq.get_frame(t), 1) == []  # not a reply
    assert pipe.counts["unexpected"] == 2
    assert pipe.feed(iq.reply_frame(a, 1.0), 2) == []
    # the second angle answered: the first torque was overtaken, so it is lost
    (s0,) = pipe.feed(iq.reply_frame(a, 2.0), 3)
    assert (s0.seq, s0.motor, s0.angle_rad, s0.torque_nm, s0.complete) == (
        0,
        "m2",
        1.0,
        None,
        False,
    )
    assert s0.host_time_ns == 2 and s0.sent_ns == 0
    # nothing more comes: at the timeout pass 1 is delivered with what it has
    assert pipe.check_timeout(5 * ms) == []
    (s1,) = pipe.check_timeout(11 * ms)
    assert (s1.seq, s1.angle_rad, s1.torque_nm) == (1, 2.0, None)
    # while draining nothing is asked, and a late answer is discarded, not misattributed
    assert pipe.frames(12 * ms) == b""
    assert pipe.feed(iq.reply_frame(t, 0.3), 13 * ms) == []
    assert pipe.counts["late_replies"] == 1 and pipe.counts["lost_replies"] == 2
    assert len(iq.parse_frames(pipe.frames(22 * ms))) == 4


# --- unplug / reconnect ------------------------------------------------------------------------


def test_unplug_is_reported_and_reconnected_while_the_other_motor_streams(
    tmp_path: Path,
) -> None:
    em1 = IqEmulator(DcMotorPlant(), link_path=tmp_path / "m1").start()
    em2 = IqEmulator(DcMotorPlant(), link_path=tmp_path / "m2").start()
    m2_samples: list[IqSample] = []
    try:
        with (
            IqMotor(em1.port, name="m1", backoff_s=(0.01, 0.05)) as m1,
            IqMotor(em2.port, name="m2", queue_size=0, on_sample=m2_samples.append) as m2,
        ):
            m1.set_angle(0.5)
            assert len(collect(m1, 20)) == 20
            sets_before = em1.stats.sets
            em1.unplug()
            time.sleep(0.3)
            assert not m1.connected
            assert m1.set_angle(0.6) is False  # a command while unplugged is refused, kept
            em1.replug()
            after = collect(m1, 20, limit_s=3.0)
            assert len(after) == 20 and m1.connected
            kinds = [e.kind for e in m1.events]
            assert kinds[:3] == ["connected", "disconnected", "reconnected"], kinds
            rec: IqEvent = next(e for e in m1.events if e.kind == "reconnected")
            assert rec.gap_s is not None and rec.gap_s >= 0.25
            assert rec.gap_start_ns is not None and em1.stats.sets > sets_before  # resent
            m2_events = [e.kind for e in m2.events]
            assert "disconnected" not in m2_events
            gap = [s for s in m2_samples if rec.gap_start_ns < s.host_time_ns < rec.host_time_ns]
            assert len(gap) > 50  # m2 went on during m1's gap
    finally:
        em1.close()
        em2.close()


def test_without_reconnect_the_stream_ends_cleanly(emulator: IqEmulator) -> None:
    with IqMotor(emulator.port, reconnect=False) as motor:
        assert len(collect(motor, 5)) == 5
        emulator.unplug()
        rest = list(motor.stream(timeout_s=2.0))
    kinds = [e.kind for e in rest if isinstance(e, IqEvent)]
    assert "disconnected" in kinds and motor.stats.disconnects == 1


# --- port errors ---------------------------------------------------------------------------


def test_wrong_port_is_one_line() -> None:
    with pytest.raises(PortError, match=r"^serial port /dev/ttyNOPE9 not found: is the adapter"):
        IqMotor("/dev/ttyNOPE9").open()


def test_busy_port_is_one_line(emulator: IqEmulator) -> None:
    with serial.Serial(emulator.port, exclusive=True):
        with pytest.raises(PortError, match=r"is busy: another program has it open$"):
            IqMotor(emulator.port).open()


def test_not_a_serial_port(tmp_path: Path) -> None:
    f = tmp_path / "plain.txt"
    f.write_text("x")
    with pytest.raises(PortError, match="is not a serial port"):
        IqMotor(str(f)).open()


def test_no_permission_is_one_line() -> None:
    master, slave = os.openpty()
    path = os.ttyname(slave)
    try:
        os.chmod(path, 0o600)
        if os.geteuid() != 0:
            os.chmod(path, 0o000)
            with pytest.raises(PortError, match="no permission to open serial port"):
                IqMotor(path).open()
            return
        # root bypasses file modes: try as 'nobody' in a forked child
        r, w = os.pipe()
        pid = os.fork()
        if pid == 0:  # pragma: no cover - child
            try:
                os.setgid(65534)
                os.setuid(65534)
                try:
                    IqMotor(path).open()
                    msg = "opened"
                except PortError as exc:
                    msg = str(exc)
                os.write(w, msg.encode())
            finally:
                os._exit(0)
        os.close(w)
        msg = os.read(r, 4096).decode()
        os.close(r)
        os.waitpid(pid, 0)
        assert msg.startswith(f"no permission to open serial port {path}: add your user")
        assert "\n" not in msg
    finally:
        os.close(master)
        os.close(slave)


def test_bad_configuration_messages() -> None:
    with pytest.raises(iq.IquartError, match=r"window must be an integer in \[1, 64\], got 0"):
        IqMotor("/dev/null", window=0)
    with pytest.raises(iq.IquartError, match="poll must be distinct fields among time, angle"):
        IqMotor("/dev/null", poll=("angle", "torquee"))
    with pytest.raises(iq.IquartError, match="rate_hz must be a positive number or None"):
        IqMotor("/dev/null", rate_hz=-1.0)
    with pytest.raises(PortError, match="port must be a device path"):
        IqMotor("")
    with pytest.raises(iq.IquartError, match="mode must be one of angle, velocity, volts"):
        IqMotor("/dev/null").command("torque", 1.0)
    with pytest.raises(PlantError, match=r"corrupt_rate must be a probability in \[0, 1\], got 2"):
        Faults(corrupt_rate=2)
    with pytest.raises(PlantError, match=r"torque_fraction must be in \[0, 1\), got 1.5"):
        SensorNoise(torque_fraction=1.5)
    with pytest.raises(PlantError, match="inertia_kgm2 must be a positive number of kg·m², got 0"):
        DcMotorParams(inertia_kgm2=0)
    with pytest.raises(PlantError, match="mode must be one of angle, velocity, volts, coast"):
        DcMotorPlant().command("spin", 1.0, t_s=0.0)
    with pytest.raises(PlantError, match="a volts command needs a finite value, got nan"):
        DcMotorPlant().command("volts", math.nan, t_s=0.0)
    with pytest.raises(PlantError, match="scenario must be one of pick, dynamic, serpentine"):
        scenario_plants("juggle")


def test_ftdi_latency_timer_helpers(tmp_path: Path) -> None:
    dev = tmp_path / "dev"
    dev.mkdir()
    (dev / "ttyUSB3").write_text("")
    link = tmp_path / "by-id-ftdi"
    link.symlink_to(dev / "ttyUSB3")
    sysfs = tmp_path / "sys"
    (sysfs / "ttyUSB3").mkdir(parents=True)
    (sysfs / "ttyUSB3" / "latency_timer").write_text("16\n")
    assert latency_timer_ms(str(link), sysfs=sysfs) == 16
    assert set_latency_timer_ms(str(link), 1, sysfs=sysfs)
    assert latency_timer_ms(str(link), sysfs=sysfs) == 1
    assert latency_timer_ms("/dev/pts/0", sysfs=sysfs) is None
    with pytest.raises(PortError, match=r"latency timer must be an integer in \[1, 255\] ms"):
        set_latency_timer_ms(str(link), 0, sysfs=sysfs)


# --- the plant: closed forms -----------------------------------------------------------------


def test_plant_volts_steady_state_and_torque_limit() -> None:
    p = DcMotorParams()
    plant = DcMotorPlant(p)
    plant.command("volts", 20.0, t_s=0.0)
    first = plant.state(p.dt_s)
    assert first.torque_nm == pytest.approx(p.torque_limit_nm)  # 20 V / 10 Ω = 2 A > 1.67 A
    plant.command("volts", 3.0, t_s=0.0)
    s = plant.state(3.0)
    # k_t i = b ω with i = (V − k_e ω)/R  =>  ω = k_t V / (k_t k_e + b R)
    kt = p.kt_nm_per_a
    assert s.velocity_rad_s == pytest.approx(
        kt * 3.0 / (kt * kt + p.viscous_nms * p.resistance_ohm)
    )


def test_plant_coast_decays_exponentially() -> None:
    p = DcMotorParams()
    plant = DcMotorPlant(p)
    plant.command("velocity", 10.0, t_s=0.0)
    w0 = plant.state(1.0).velocity_rad_s
    plant.command("coast", None, t_s=1.0)
    w = plant.state(1.2).velocity_rad_s
    assert w == pytest.approx(w0 * math.exp(-p.viscous_nms / p.inertia_kgm2 * 0.2), rel=0.01)
    assert plant.state(1.3).torque_nm == 0.0


def test_plant_angle_hold_against_gravity() -> None:
    pick = scenario_plants("pick")["m1"]
    pick.command("angle", 0.0, t_s=0.0)
    s = pick.state(3.0)
    # static balance: (k_t kp / R) · error = m g l cos(θ) (error small)
    p = pick.params
    stiffness = p.kt_nm_per_a * p.angle_kp_v_per_rad / p.resistance_ohm
    expected = -0.08 * 9.81 * 0.05 / stiffness
    assert s.angle_rad == pytest.approx(expected, rel=0.02)
    assert s.torque_nm == pytest.approx(0.08 * 9.81 * 0.05 * math.cos(s.angle_rad), rel=1e-3)
    serp = scenario_plants("serpentine")
    assert list(serp) == ["m1"]


# --- the official client over the pty --------------------------------------------------------


def test_iqmotion_client_talks_to_the_emulator(emulator: IqEmulator) -> None:
    import iqmotion as iqm  # test dependency (pyproject test extra): never skipped

    com = iqm.SerialCommunicator(emulator.port, baudrate=2_000_000)
    try:
        module = iqm.ServoModule(com, 0)
        angle_ctrl = "multi_turn_angle_control"
        module.set(angle_ctrl, "ctrl_angle", 0.5)
        time.sleep(0.4)
        for client, name in (
            (angle_ctrl, "obs_angular_displacement"),
            (angle_ctrl, "obs_angular_velocity"),
            ("brushless_drive", "est_motor_torque"),
            ("brushless_drive", "est_motor_amps"),
            ("system_control", "time"),
        ):
            value = module.get(client, name, time_out=0.5)
            last: TruthRecord = emulator.truth()[-1]
            assert last.key == iq.entry(f"{client}.{name}").key
            assert value == last.value, name
        assert module.get(angle_ctrl, "obs_angular_displacement") == pytest.approx(0.5, abs=2e-3)
        assert module.get(angle_ctrl, "ctrl_mode") == iq.CTRL_MODES["angle"]
        module.set(angle_ctrl, "angle_Kp", 12.5)
        assert module.get(angle_ctrl, "angle_Kp") == 12.5
        assert emulator.plant.kp == 12.5  # type: ignore[attr-defined]
        module.set(angle_ctrl, "ctrl_velocity", -2.0)
        module.coast()
        time.sleep(0.05)
        assert emulator.plant.mode == "coast"  # type: ignore[attr-defined]
    finally:
        del com


# --- CLI -------------------------------------------------------------------------------------


def test_cli_emulate_iq_serves_one_pty_per_motor_until_interrupted() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "hardware.cli_iq", "--scenario", "pick", "--seed", "3"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        line = json.loads(proc.stdout.readline())
        assert set(line["ptys"]) == {"m1", "m2"} and line["pty"] == line["ptys"]["m1"]
        for name, port in line["ptys"].items():
            with IqMotor(port, name=name) as motor:
                s = collect(motor, 3)
                assert len(s) == 3 and s[-1].motor == name
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=10)
        assert proc.returncode == 0, err
        assert out == ""
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_cli_bad_scenario_is_one_line(cli: object) -> None:
    code, _, err = cli("emulate", "iq", "--scenario", "juggle")  # type: ignore[operator]
    assert code == 2
    assert err.strip().count("\n") == 0 and "invalid choice: 'juggle'" in err


def test_a_pass_goes_out_in_one_write() -> None:
    """A pass split across writes would mix instants when the host is held up between
    them (docs/hardware-iq.md, "Samples"): with room for one pass and a bit, one pass
    is written; the rest of the window waits until a whole pass fits."""

    def pipeline(window: int) -> PollPipeline:
        return PollPipeline(name="m1", module_id=0, poll=("time", "angle", "velocity"),
                            window=window, rate_hz=None, reply_timeout_ns=10_000_000)  # fmt: skip

    pipe = pipeline(5)
    tm, a, v = pipe.entries
    first = iq.parse_frames(pipe.frames(0))
    assert [m.key for m in first] == [tm.key, a.key, v.key]  # not 5: no half pass
    assert pipe.frames(0) == b""  # 2 free slots: too few for the next pass
    assert pipe.feed(iq.reply_frame(tm, 1.0), 1) == []  # 3 free slots now
    second = iq.parse_frames(pipe.frames(1))
    assert [m.key for m in second] == [tm.key, a.key, v.key]  # the whole next pass
    narrow = pipeline(2)  # a window narrower than a pass still polls, as many gets as fit
    assert len(iq.parse_frames(narrow.frames(0))) == 2
