"""The serpentine digital twin (sim2d.serpentine) against known physics and the thesis.

Checks, for the Table 6.2 cylinders at position B (where the thesis estimated
radii, Table 6.1): the links that close do so on the circle of radius R_O + R_G
around the object (Fig. 6.3), successive contact hinges subtend α_i (eq. 6.1.1),
the count of closing links matches that geometry, the radius from the simulated
Δφ is within 5 % (eq. 6.1.5), and the Fig. 6.9 controller halts at τ ≥ 0.35 N·m
with n_c ≥ n_f (eq. 6.2.2). And the rig of Fig. 6.7: every Table 6.2 cylinder
fits at A, B and C, and how far the chain reaches at each.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sim2d.serpentine import (
    ChainGeometry,
    ChainPlant,
    ChainResult,
    CylinderSpec,
    LockModel,
    SerpentineSimError,
    simulate_grasp,
)
from sim2d.serpentine_rig import check_layout
from sim2d.serpentine_setup import round_object
from sim2d.world import SimConfig
from twin.library import load_library
from twin.serpentine import grasp_design, link_angle
from twin.trial import signal_kind, unit_of

GEOM = ChainGeometry()
RHO_TOL_M = 1e-3

#: Table 6.2 rows used here: radius (m), μ; masses from assets/objects_t6.json (estimated).
TABLE_6_2 = {
    "spool": (0.0325, 0.4, 0.25),
    "coffee": (0.050, 0.4, 0.30),
    "towel": (0.060, 0.3, 0.15),
}
#: More Table 6.2 rows, for the positions A and C.
OTHERS = {"tape": (0.039, 0.4, 0.05), "oil": (0.0285, 0.5, 0.136)}


def _spec(key: str, position: str = "B") -> CylinderSpec:
    r, mu, m = {**TABLE_6_2, **OTHERS}[key]
    return CylinderSpec(r, GEOM.position_x(position), mass_kg=m, mu=mu)


@pytest.fixture(scope="module")
def grasps() -> dict[str, ChainResult]:
    return {key: simulate_grasp([_spec(key)], geometry=GEOM) for key in TABLE_6_2}


def _predicted_closing_links(radius: float, first_link: int, psi1: float) -> int:
    """Links that close on the cylinder by the Fig. 6.3 geometry alone.

    From the first contact (its hinge at polar angle ψ_1 on the circle R_O + R_G),
    each further link's contact hinge sits α_i (eq. 6.1.1) further round (CW);
    it counts while a link is left and its pad clears the palm (hinge y ≥ R_G).
    """
    rho = radius + GEOM.rg_m
    alpha = link_angle(radius, rg_m=GEOM.rg_m, link_m=GEOM.link_m)
    count = 1
    for m in range(1, GEOM.n_links - first_link + 1):
        if radius + rho * math.sin(psi1 - m * alpha) < GEOM.rg_m:
            break
        count += 1
    return count


@pytest.mark.parametrize("key", list(TABLE_6_2))
def test_closing_links_sit_on_the_fig_6_3_circle(grasps: dict[str, ChainResult], key: str) -> None:
    res = grasps[key]
    radius = TABLE_6_2[key][0]
    rho = radius + GEOM.rg_m
    seq = res.closing_sequence()
    assert len(seq) >= 3
    for c in seq:  # at the instant each pad first pressed the object
        assert c.hinge_distance_m == pytest.approx(rho, abs=RHO_TOL_M)
    centre = res.final_poses[0, :2]
    for c in seq:  # and still at the end of the hold
        d = float(np.linalg.norm(res.final_hinges[c.link] - centre))
        assert d == pytest.approx(rho, abs=RHO_TOL_M)
    assert len(seq) == _predicted_closing_links(radius, seq[0].link, seq[0].polar_angle)


@pytest.mark.parametrize("key", list(TABLE_6_2))
def test_successive_contact_hinges_subtend_alpha_i(
    grasps: dict[str, ChainResult], key: str
) -> None:
    res = grasps[key]
    radius = TABLE_6_2[key][0]
    alpha = link_angle(radius, rg_m=GEOM.rg_m, link_m=GEOM.link_m)
    seq = res.closing_sequence()
    centre = res.final_poses[0, :2]
    for a, b in itertools.pairwise(seq):
        # central angle from the hinge positions (world geometry) ...
        ua = res.final_hinges[a.link] - centre
        ub = res.final_hinges[b.link] - centre
        cos = float(ua @ ub / (np.linalg.norm(ua) * np.linalg.norm(ub)))
        assert math.acos(cos) == pytest.approx(alpha, rel=0.03)
        # ... and from the polar angles recorded at contact (CW closing)
        assert a.polar_angle - b.polar_angle == pytest.approx(alpha, rel=0.03)


@pytest.mark.parametrize("key", list(TABLE_6_2))
def test_radius_from_simulated_dphi_within_5_percent(
    grasps: dict[str, ChainResult], key: str
) -> None:
    res = grasps[key]
    radius = TABLE_6_2[key][0]
    alpha = link_angle(radius, rg_m=GEOM.rg_m, link_m=GEOM.link_m)
    est = res.radius_estimate()
    assert est.n_contacts == len(res.closing_sequence()) >= 3
    assert len(est.dphis) == est.n_contacts - 2  # the first difference is left out
    for dphi in est.dphis:  # motor-angle steps between successive contacts read α_i
        assert dphi == pytest.approx(alpha, rel=0.03)
    assert est.radius_m == pytest.approx(radius, rel=0.05)


@pytest.mark.parametrize(("key", "position"), [("coffee", "B"), ("towel", "A"), ("tape", "A")])
def test_controller_halts_at_limit_torque_with_n_f_links(key: str, position: str) -> None:
    res = simulate_grasp([_spec(key, position)], geometry=GEOM)
    radius, mu, _ = {**TABLE_6_2, **OTHERS}[key]
    n_f = grasp_design(radius, mu, palm=True, design=GEOM.design).n_f
    assert n_f == {"coffee": 2, "towel": 3, "tape": 2}[key]  # Table 6.2 n_f column
    assert res.halted and res.final_state == "halt"
    a0 = [e for e in res.events if e.guard == "A0"]
    a1 = [e for e in res.events if e.guard == "A1"]
    assert len(a1) == 1 and a1[0].values["tau"] >= 0.35
    assert len(a0) >= n_f
    for ev in a0:  # every detected torque drop follows a simulated unlock
        assert any(0.0 <= ev.t - u.t <= 0.1 for u in res.unlocks)
    out = res.outcome_of()
    assert res.outcome == "held" and out.moved_m < 2e-3 and len(out.holding_links) >= n_f


def test_unlocks_closer_than_the_refractory_time_count_once(
    grasps: dict[str, ChainResult],
) -> None:
    """At B the spool's last two locks open 42 ms apart: one torque drop (A0) for two
    unlocks, so n_c stays below n_f and the S0 guard ends the grasp, which still holds."""
    res = grasps["spool"]
    first, second = res.unlocks[:2]
    assert second.t - first.t < 0.1  # DetectorConfig.refractory_s
    assert [e.guard for e in res.events] == ["A0", "B0", "S0"]
    assert res.final_state == "stall" and res.outcome == "held"
    assert len(res.outcome_of().holding_links) == 3


def test_trajectory_uses_the_trial_signal_names(grasps: dict[str, ChainResult]) -> None:
    res = grasps["coffee"]
    tr = res.trajectory
    assert tr.source == "simulated" and tr.events == res.events
    assert signal_kind("m1.angle") == "motor" and unit_of("m1.torque") == "N·m"
    for k in range(1, GEOM.n_links + 1):
        assert f"link{k}.angle" in tr and f"link{k}.force" in tr
        assert signal_kind(f"link{k}.force") == "link"
    assert all(f"object.{q}" in tr for q in ("x", "y", "theta"))
    assert tr.t[1] - tr.t[0] == pytest.approx(1e-3)
    # motor angle (from the last link's absolute angle) = Σ hinge closing angles
    total = sum(tr[f"link{k}.angle"] for k in range(1, GEOM.n_links + 1))
    np.testing.assert_allclose(tr["m1.angle"], total, atol=1e-9)
    assert float(np.max(tr["m1.torque"])) <= 0.5 + 1e-12  # the motor's limit (§6.2.1)


def test_same_inputs_give_identical_runs(grasps: dict[str, ChainResult]) -> None:
    again = simulate_grasp([_spec("spool")], geometry=GEOM)
    first = grasps["spool"]
    assert first.trajectory.names == again.trajectory.names
    for name in first.trajectory.names:
        assert np.array_equal(first.trajectory[name], again.trajectory[name]), name
    assert np.array_equal(first.trajectory.t, again.trajectory.t)
    assert first.events == again.events and first.contacts == again.contacts
    assert first.unlocks == again.unlocks and first.objects == again.objects


def test_two_objects_are_taken_by_different_links() -> None:
    near = CylinderSpec(0.040, GEOM.position_x("A"), mass_kg=0.2, mu=0.4, name="object")
    far = CylinderSpec(0.020, 0.130, mass_kg=0.1, mu=0.4, name="object2")
    res = simulate_grasp([near, far], geometry=GEOM)
    assert res.halted and res.final_state == "stall"  # §6.2.4: stop at peak torque
    on_near = {c.link for c in res.object_contacts("object")}
    on_far = {c.link for c in res.object_contacts("object2")}
    assert on_near and on_far and not on_near & on_far
    assert max(on_near) < min(on_far)  # proximal links on the near one (Fig. 6.1)
    assert min(on_far) - max(on_near) > 1  # a link between touches neither (Fig. 6.12)
    assert res.outcome == "held"
    with pytest.raises(SerpentineSimError, match="needs at least 3 successive link contacts"):
        res.radius_estimate("object2")
    with pytest.raises(SerpentineSimError, match="name the object"):
        res.radius_estimate()


def test_a_push_after_the_halt_holds_or_breaks_the_grasp() -> None:
    light = simulate_grasp([_spec("coffee")], geometry=GEOM, disturbance_n=(5.0, 0.0))
    strong = simulate_grasp([_spec("coffee")], geometry=GEOM, disturbance_n=(20.0, 0.0))
    broken = simulate_grasp([_spec("coffee")], geometry=GEOM, disturbance_n=(50.0, 0.0))
    assert light.outcome == "held"
    assert strong.outcome == "slipped" and strong.outcome_of().moved_m >= 2e-3
    assert broken.outcome == "dropped" and not broken.outcome_of().holding_links


def test_an_object_out_of_reach_is_dropped() -> None:
    # the last pad's reach along the palm: O_1's x + n d + R_G
    reach = GEOM.base_m[0] + GEOM.n_links * GEOM.link_m + GEOM.rg_m
    res = simulate_grasp([CylinderSpec(0.01, reach + 0.04)], geometry=GEOM, duration_s=7.0)
    assert not res.object_contacts() and res.outcome == "dropped"
    assert res.final_state == "stall"  # S0: the torque sat at the limit, too few links


def test_without_the_lever_low_pass_the_impact_unlocks_too_early() -> None:
    res = simulate_grasp([_spec("coffee")], geometry=GEOM, lock=LockModel(lever_time_s=0.0))
    first = res.closing_sequence()[0]
    assert res.unlocks[0].t - first.t <= 2e-3  # the impact spike alone released the lock
    assert res.final_state != "halt"  # the Δτ detector saw no drop at that unlock


def test_bad_inputs_raise_clear_errors() -> None:
    with pytest.raises(SerpentineSimError, match="cylinder radius must be a finite number > 0"):
        CylinderSpec(-0.03, 0.1)
    with pytest.raises(SerpentineSimError, match="overlaps the open chain"):
        simulate_grasp([CylinderSpec(0.05, GEOM.base_m[0] + 0.03)])
    with pytest.raises(SerpentineSimError, match="overlap"):
        simulate_grasp([CylinderSpec(0.03, 0.11), CylinderSpec(0.03, 0.15, name="other")])
    with pytest.raises(SerpentineSimError, match="names must be unique"):
        simulate_grasp([CylinderSpec(0.02, 0.11), CylinderSpec(0.02, 0.2)])
    with pytest.raises(SerpentineSimError, match="off the palm"):
        simulate_grasp([CylinderSpec(0.02, 0.5)])
    with pytest.raises(SerpentineSimError, match="needs at least one cylinder"):
        simulate_grasp([])
    with pytest.raises(SerpentineSimError, match="is reserved"):
        CylinderSpec(0.02, 0.11, name="link2")
    with pytest.raises(SerpentineSimError, match="lowercase identifier"):
        CylinderSpec(0.02, 0.11, name="Object")
    with pytest.raises(SerpentineSimError, match="palm position must be 'A', 'B' or 'C'"):
        GEOM.position_x("D")
    with pytest.raises(SerpentineSimError, match="duration_s must be a finite number > 0"):
        simulate_grasp([CylinderSpec(0.02, 0.11)], duration_s=0.0)
    with pytest.raises(SerpentineSimError, match="gravity must be 0"):
        ChainPlant([CylinderSpec(0.02, 0.11)], config=SimConfig())
    with pytest.raises(SerpentineSimError, match="more than R_G"):
        ChainGeometry(base_m=(0.0, 0.02))
    with pytest.raises(SerpentineSimError, match="housing_radius_m must be a finite number > 0"):
        ChainGeometry(housing_radius_m=0.0)


# --------------------------------------------------------------------------- positions


def _table_6_2() -> list[str]:
    return sorted(o.name for o in load_library().objects if o.table == "6.2")


@pytest.mark.parametrize("position", ["A", "B", "C"])
def test_every_table_6_2_cylinder_fits_at_a_b_and_c(position: str) -> None:
    """Issue 4: the thesis placed all seven at A, B and C (Table 6.2); so does the rig,
    with room for a ±5 mm placement error (a sweep's ``placement``)."""
    names = _table_6_2()
    assert len(names) == 7
    for name in names:
        obj = round_object(name)
        for dx in (-0.005, 0.0, 0.005):
            x = GEOM.position_x(position) + dx
            check_layout([CylinderSpec(obj.radius_m, x, mass_kg=obj.mass_kg, mu=obj.mu)], GEOM)
    assert GEOM.position_x("C") - GEOM.position_x("A") == pytest.approx(0.160)  # Fig. 6.7


def test_position_a_closes_the_proximal_links_and_c_only_the_last() -> None:
    """Fig. 6.7's positions are 80 mm apart, and the 215 mm chain sweeps about O_1: at
    A the first links close on the object, at C only link 5 reaches it. A cylinder that
    needs one link (n_f = 1) is held at C, one that needs two is pinned by one and
    counts as slipped (docs/sim2d-serpentine.md, "Positions")."""
    tape_a = simulate_grasp([_spec("tape", "A")], geometry=GEOM)
    assert [c.link for c in tape_a.closing_sequence()] == [1, 2, 3]
    oil_c = simulate_grasp([_spec("oil", "C")], geometry=GEOM)
    coffee_c = simulate_grasp([_spec("coffee", "C")], geometry=GEOM)
    for res in (oil_c, coffee_c):
        assert [c.link for c in res.object_contacts()] == [5]
        assert res.outcome_of().holding_links == (5,) and res.outcome_of().moved_m < 2e-3
    assert oil_c.outcome == "held" and oil_c.outcome_of().n_f == 1
    assert coffee_c.outcome == "slipped" and coffee_c.outcome_of().n_f == 2


def test_the_chain_steps_by_chipmunks_own_step_and_keeps_it_through_unlocks() -> None:
    # BatchedWorld calls cpSpaceStep itself (no pending adds, only its own handlers);
    # locks (a gear removed) and pawls (a spring added) between steps keep that valid
    # (the Python path of the plant: sim2d.serpentine_native off)
    from functools import partial

    import pymunk

    import sim2d.serpentine_native as serpentine_native

    g = ChainGeometry()
    plant = ChainPlant([CylinderSpec(0.05, g.position_x("B"), mass_kg=0.3, mu=0.4)], geometry=g)
    serpentine_native.NATIVE = False
    try:
        for _ in range(3000):
            plant.advance(True)
    finally:
        serpentine_native.NATIVE = True
    assert plant._native is False
    assert isinstance(plant.world._stepper, partial)  # Chipmunk's step, not Space.step
    assert len(plant.unlock_log) >= 1  # a lock opened (its gear left the space) meanwhile
    pawls = [c for c in plant.world.space.constraints if isinstance(c, pymunk.DampedRotarySpring)]
    assert pawls  # and a pawl was added
