"""The emulated rigs' twins answer a module's read with the state of *its* time.

Both pick modules share one PickTwin, and the serpentine twin is stepped by its own
ticker: the twin may already be past the time an emulator took for a reply (its
thread was held up in between). The reply must then carry the state of that time,
or its angle would be newer than its ``system_control.time`` (a torn sample;
docs/recording-devices.md, "Torn samples")."""

from __future__ import annotations

from hardware.serpentine_plant import SerpentineTwin
from hardware.sim_plants import PickTwin, default_pick_scene


def test_the_pick_twin_answers_a_late_read_from_its_history() -> None:
    twin = PickTwin(default_pick_scene())
    twin.command(1, "velocity", 0.4, t_s=0.0)
    twin.command(0, "velocity", -0.2, t_s=0.0)
    states = {}
    for k in range(1, 601):
        t = k * twin.dt_s
        states[k] = (twin.state(0, t), twin.state(1, t))  # read on time, as each step is made
    assert states[600][1].angle_rad > states[300][1].angle_rad + 0.1  # the motors moved
    # both motors read late, after the twin reached 0.6 s: the states of 0.3 s, not 0.6 s
    assert twin.state(0, 0.3) == states[300][0] and twin.state(1, 0.3) == states[300][1]
    assert twin.state(1, 0.3004) == states[300][1]  # the step at or before the time
    assert twin.time_s == 0.6  # reading the past does not step the twin
    assert twin.state(1, 0.6) == states[600][1]  # the present as before


def test_the_serpentine_twin_answers_a_late_read_from_its_history() -> None:
    twin = SerpentineTwin()
    twin.command("velocity", 2.0, t_s=0.0)  # close the chain
    states = {}
    for k in range(1, 401):
        t = k * twin.dt_s
        states[k] = twin.motor_state(t)
    assert abs(states[400].angle_rad - states[100].angle_rad) > 0.05  # the tendon moved
    assert twin.motor_state(100 * twin.dt_s) == states[100]
    assert twin.motor_state(400 * twin.dt_s) == states[400]
