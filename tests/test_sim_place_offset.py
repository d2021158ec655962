"""The closed-loop place with the motor axis off the pivot (sim2d.tipping_place;
docs/sim2d-tipping.md, "Pivot offsets")."""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np
import pytest

from sim2d.arm_plant import TippingSimError, TorqueSensing
from sim2d.sweep_trials import TrialSpec, pick_scene_for
from sim2d.tipping import TippingResult, simulate
from sim2d.tipping_place import (
    finger1_angle,
    grasp_theta_m2,
    landing,
    offset_place_guards,
    theta_m1_at,
    tip_grasps,
)
from sim2d.tipping_scene import (
    PLACE_GATE_RAD,
    PickScene,
    guard_levels,
    pick_scene,
    sim_place_config,
    theta_star,
)
from twin.geometry import PlanarObject, Polygon, rot2
from twin.quasistatic import plan_pick

DELTA = 0.09
Q = (-0.03, 0.075)
R = (0.03, 0.075 + math.sqrt(DELTA**2 - 0.06**2))
PLACE_PATH = ["D0bar", "B0", "A1", "E0", "D0"]


@functools.cache
def _box(offset_mm: int) -> PickScene:
    obj = PlanarObject(Polygon.box(0.06, 0.2), mass=0.3)
    plan = plan_pick(obj, q=Q, r=R, delta=DELTA, mu=0.5, lift_height=0.02)
    return pick_scene(plan, pivot_offset_m=offset_mm / 1000)


@functools.cache
def _place(offset_mm: int, noise: float = 0.0, seed: int = 0) -> TippingResult:
    sensing = TorqueSensing(noise_fraction=noise)
    return simulate(_box(offset_mm), task="place", seed=seed, sensing=sensing)


def _kw(scene: PickScene) -> dict[str, int]:
    return {"pivot_vertex": scene.plan.pivots[0], "face": scene.plan.edges[0]}


def _events(res: TippingResult) -> dict[str, float]:
    return {e.guard: e.t for e in res.events}


def _corner_x(scene: PickScene, res: TippingResult, k: int) -> float:
    tr = res.trajectory
    v = scene.plan.obj.polygon.vertices[scene.plan.pivots[0]]
    return float(tr["object.x"][k] + (rot2(float(tr["object.theta"][k])) @ v)[0])


def test_offset_zero_keeps_the_theta_m1_guards() -> None:
    cfg = sim_place_config(_box(0))
    assert [c.signal for c in cfg.b0.conditions] == ["tau_excess_mean", "theta_m1"]
    assert cfg.b0_landed is not None
    assert [(c.signal, c.op, c.threshold) for c in cfg.b0_landed.conditions] == [
        ("theta_m1", "<=", 0.0)
    ]


def test_an_offset_puts_b0_and_e0_on_theta_m2() -> None:
    scene = _box(10)
    cfg = sim_place_config(scene)
    star = theta_star(scene)
    assert star is not None
    b0, e0 = offset_place_guards(scene, star, guard_levels(scene).balance_nm, PLACE_GATE_RAD)
    assert cfg.b0 == b0 and cfg.b0_landed == e0
    assert [c.signal for c in b0.conditions] == ["theta_m2"]
    assert [c.signal for c in e0.conditions] == ["theta_m2", "tau_m1"]
    # E0's θ_M2: the upright object in the C1–C2 grasp is the pick's A0 pose, where
    # Regrasp CCW has turned M2 by the start gap from 0
    assert e0.conditions[0].threshold == pytest.approx(scene.start_gap_rad, abs=0.01)


def test_tip_grasps_are_the_last_and_first_tips() -> None:
    assert tip_grasps(_box(10).plan) == ("C2'", "C2")


def _landing(scene: PickScene, **kw: Any) -> tuple[float, float]:
    plan = scene.plan
    return landing(
        plan.obj,
        scene.geometry,
        c1_obj=scene.centres["C1"],
        theta_end=plan.theta_end,
        clearance_m=scene.clearance_m,
        theta_start=scene.place_theta[0],
        **_kw(scene),
        **kw,
    )


def test_landing_predicts_where_the_corner_touches_the_table() -> None:
    scene, res = _box(10), _place(10)
    th1, x = _landing(scene, lower_sign=-scene.lift_sign)
    tr = res.trajectory
    k = int(np.argmax(~np.isnan(tr["ground.px"])))  # first table contact
    # the sim's box settles 0.5° on the fingers while it is carried: ~1° of M1 here
    assert math.degrees(abs(th1 - float(tr["m1.angle"][k]))) < 1.5
    assert abs(x - _corner_x(scene, res, k)) < 1.5e-3
    # 10 mm above P the object lands about 10 mm off P, not on it
    assert abs(x - scene.pivot[0]) > 8e-3


def test_landing_raises_if_the_corner_never_reaches_the_table() -> None:
    scene = _box(10)
    with pytest.raises(TippingSimError, match="does not reach the table"):
        _landing(scene, lower_sign=scene.lift_sign, max_rad=0.2)  # raising, not lowering


@pytest.mark.parametrize("offset_mm", [0, 10])
def test_the_finger1_model_gives_the_simulated_angle(offset_mm: int) -> None:
    """No slip at the corner, finger 1 on C1's face: exact given the corner's x."""
    scene, res = _box(offset_mm), _place(offset_mm)
    ev, tr = _events(res), res.trajectory
    f1 = np.hypot(tr["p1.fx"], tr["p1.fy"])
    ks = [k for k in range(int(ev["D0bar"] * 1000) + 200, int(ev["B0"] * 1000), 100)]
    ks = [k for k in ks if f1[k] > 1.0]  # leaning on finger 1
    assert len(ks) >= 10
    r_f = scene.layout.finger_radius_m
    for k in ks:
        seen = float(tr["object.theta"][k])
        model = finger1_angle(
            scene.plan.obj,
            scene.geometry,
            corner_x=_corner_x(scene, res, k),
            radius_m=r_f,
            theta_m1=float(tr["m1.angle"][k]),
            ref=seen,
            **_kw(scene),
        )
        assert math.degrees(abs(model - seen)) < 0.6
        back = theta_m1_at(
            scene.plan.obj,
            scene.geometry,
            corner_x=_corner_x(scene, res, k),
            radius_m=r_f,
            theta=model,
            ref=float(tr["m1.angle"][k]),
            **_kw(scene),
        )
        assert back == pytest.approx(float(tr["m1.angle"][k]), abs=1e-9)


def test_with_an_offset_theta_m1_is_not_the_object_angle_but_theta_m2_is() -> None:
    """In the first tip-back C1, C2' and the table clamp the box: it turns with the
    end-effector (θ_M2) at every offset, while θ_M1 runs several degrees ahead."""
    for offset_mm in (10, 20):
        scene, res = _box(offset_mm), _place(offset_mm)
        ev, tr = _events(res), res.trajectory
        n1 = scene.plan.obj.polygon.inward_normals[scene.plan.edges[0]]
        c1 = scene.centres["C1"] + scene.clearance_m * n1
        k0, k1 = int(ev["D0bar"] * 1000) + 300, int(ev["B0"] * 1000)
        th2 = tr["m2.angle"][k0:k1]
        seen = tr["object.theta"][k0:k1]
        model = np.array(
            [grasp_theta_m2(scene.geometry, c1, scene.centres["C2'"], float(t)) for t in seen]
        )
        assert float(np.max(np.abs(model - th2))) < math.radians(0.6)
        assert float(np.max(tr["m1.angle"][k0:k1] - seen)) > math.radians(4.0)


def test_the_box_at_10_mm_is_placed_upright_where_it_started() -> None:
    for noise, seed in ((0.0, 0), (0.2, 1)):
        res = _place(10, noise, seed)
        assert [e.guard for e in res.events] == PLACE_PATH
        assert res.outcome == "held" and res.final_state == "released"


def test_the_box_at_30_mm_ends_upright() -> None:
    """Before: tipped onto its side (−90°). Now upright, its corner slid about 20 mm."""
    res = _place(30, 0.2, 0)
    assert res.outcome in ("held", "slipped") and res.final_state == "released"
    assert abs(float(res.trajectory["object.theta"][-1])) < 0.02


@pytest.mark.parametrize(
    ("name", "offset_mm"),
    [("t41-06-potato-chip-carton", 10), ("t41-09-pencil-case", 20), ("t41-02-aluminium-8020", 30)],
)
def test_library_places_with_an_offset_are_held(name: str, offset_mm: int) -> None:
    """The potato-chip carton at 10 mm is the case the θ_M1 − θ_M1(D̄0) reference
    dropped; the other two were dropped before (tipped over)."""
    spec = TrialSpec.make("pick", {"object": name, "pivot_offset": offset_mm / 1000})
    scene = pick_scene_for(spec)
    res = simulate(scene, task="place", seed=0)
    assert res.outcome == "held" and res.final_state == "released"
