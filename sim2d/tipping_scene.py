"""The scene of a simulated tipping pick/place, built from a quasi-static plan (§4.1-4.2).

:func:`pick_scene` places the direct-drive arm for a :class:`twin.pick_plan.PickPlan`:

* finger C1 (``finger1``) on the arm's hinge, its circle touching the object
  at the plan's ``q`` (centre one radius out along the outward normal);
* the motor axis (the arm's ``base``) on the segment from the first pivot P
  to that centre, ``pivot_offset_m`` above P (0 by default: "if the centre of
  rotation of the end-effector is on the pivot, it is possible to tip over the
  object with no sliding", §4.1.2 Discussion; the thesis' arm ran with 5-35 mm);
  link A is sized to reach the hinge, so both motors read 0 at the start;
* the second finger a fixed distance from C1 (the centres of the plan's C2
  contact), turned ``start_gap_rad`` clockwise about C1 so that Regrasp CCW
  brings it into contact, as the thesis' precondition requires ("one of the
  two fingers is already in contact", §4.2.2).

:func:`sim_pick_config` / :func:`sim_place_config` calibrate the state
machines' guards to this plant. The thesis' thresholds (eqs. 4.2.1-4.2.6) are
empirical values of its arm; with first-principles signed torques some of its
comparisons fire on the other sign and none of its numbers scales with the
object. docs/sim2d-tipping.md has the table and the reasons.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from sim2d.arm_plant import SAMPLE_PERIOD_S, Layout, TippingSimError, check_positive
from sim2d.tipping_place import offset_place_guards
from twin.arm import ArmGeometry
from twin.fsm import Condition, Guard
from twin.geometry import FloatArray, rot2
from twin.pick_fsm import (
    ARM_AFTER_SWING,
    ARM_AFTER_TRAVEL,
    GUARD_LIFTED,
    LIFT_RAD_S,
    REGRASP_RAD_S,
    THETA_ZERO_TOL_RAD,
    TIP_RAD_S,
    ArmActions,
    ArmCommand,
    FinalRegrasp,
    PickConfig,
    PlaceConfig,
    RegraspBack,
)
from twin.pick_plan import PickPlan
from twin.pick_search import lift_arc

#: Finger circle radius, m (thin rods; World.add_kinematic's default).
FINGER_RADIUS_M = 0.002
#: Link B of the dd-arm (assets/arms.json); it does not move the fingers.
LINK_B_M = 0.10
#: Second finger's start: turned this far CW about C1 from its C2 contact, rad.
START_GAP_RAD = 0.15
#: Gap left between finger 1 and the object at the start, m: "in contact" to
#: within 0.5 mm, so the regrasp does not wedge the object between two rigid fingers.
CLEARANCE_M = 5e-4
#: Fraction of the weight a finger must press with for a contact guard (A0, A1, C0).
CONTACT_FRACTION = 0.25
#: B0 fires once the fingers' moment about the axis is past zero by this fraction
#: of the tipping moment at θ = 0 (the CoM just past the pivot).
BALANCE_FRACTION = 0.1
#: Lift-motor travel that ends a lift (GUARD_LIFTED, "L0"), rad.
LIFT_TRAVEL_RAD = 0.3
#: Reading error the guards are designed to tolerate (§4.2.1: ±20 %).
DESIGN_ERROR = 0.2
#: B1 also needs θ_M1 this far into the lift window [θ_L, θ_end] (not in the thesis).
LIFT_GATE_FRACTION = 0.5
#: Place: torque readings averaged by the first tip-back's B0 (0.3 s at 10 ms), samples.
PLACE_MEAN_WINDOW = 30
#: Place: B0 fires this far (rad) of tip-back before θ*, by its band (the mean lags a little).
PLACE_BALANCE_MARGIN_RAD = 0.15
#: Place: B0 can fire only within this angle (rad) above the plan's θ* (not in the thesis).
PLACE_GATE_RAD = 0.25
#: Place: A1's level as a fraction of the weight's moment about C1 at θ*.
A1_PLACE_FRACTION = 0.4


@dataclass(frozen=True)
class PickScene:
    """A plan, the arm placed for it and the loads the guards are calibrated on.

    ``layout`` is the pick's initial state (object standing, finger 1 touching
    at ``q``). ``centres`` maps ``C1``/``C2``/``C2'`` to finger-centre points
    (object frame, m). ``pivot`` (2,) the first pivot P (world). ``lift_sign``
    is the sign of θ̇_M1 that raises the end-effector at the end of the tip.
    ``weight_n`` m·g; ``tip_moment_nm`` W·|x_CoM − x_P| at θ = 0;
    ``hold_moment_nm`` the weight's moment about the axis at θ_end;
    ``lift_window`` (θ_min, θ_end), rad: the orientations at which C1 and the
    lift finger alone can hold the object (``twin.equilibrium.gravity_arcs``).
    ``clearance_m`` the start gap of finger 1. ``place_pose``/``place_theta``:
    where a closed-loop place starts — the pick's ideal end, the object at
    θ_end raised by ``LIFT_TRAVEL_RAD`` of the lift motor, resting on finger 1
    — and ``lifted_moment_nm`` the weight's axis moment there.
    ``final_regrasp``: ``"ccw"``/``"cw"``, the turn of the plan's regrasp
    before the lift about C1, or None if the plan lifts with the second tip's grasp.
    """

    plan: PickPlan
    layout: Layout
    centres: dict[str, FloatArray]
    pivot: FloatArray
    pivot_offset_m: float
    start_gap_rad: float
    lift_sign: float
    lift_grasp: str
    weight_n: float
    tip_moment_nm: float
    hold_moment_nm: float
    lift_window: tuple[float, float]
    clearance_m: float = 0.0
    place_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    place_theta: tuple[float, float] = (0.0, 0.0)
    lifted_moment_nm: float = 0.0
    final_regrasp: str | None = None

    @property
    def geometry(self) -> ArmGeometry:
        """The arm, placed in the world."""
        return self.layout.geometry

    @property
    def delta_m(self) -> float:
        """Distance between the finger centres (m); the plan's δ is between contacts."""
        return self.geometry.delta_m

    def axis_moment(self, theta: float) -> float:
        """|moment| (N·m) of the weight about the motor axis with the object turned θ about P."""
        obj = self.plan.obj
        v = obj.polygon.vertices[self.plan.pivots[0]]
        com = self.pivot + rot2(theta) @ (obj.com - v)
        return self.weight_n * abs(float(com[0]) - self.geometry.base[0])


def _unit(v: FloatArray) -> FloatArray:
    return np.asarray(v / np.linalg.norm(v), dtype=np.float64)


def _world(p: FloatArray, pose: FloatArray) -> FloatArray:
    return np.asarray(rot2(float(pose[2])) @ p + pose[:2], dtype=np.float64)


def _clearance(plan: PickPlan, point_obj: FloatArray) -> float:
    """Signed distance (m) of an object-frame point outside the polygon (< 0 inside)."""
    poly = plan.obj.polygon
    e = poly.edge_vectors / np.linalg.norm(poly.edge_vectors, axis=1)[:, None]
    rel = point_obj - poly.vertices
    inside = e[:, 0] * rel[:, 1] - e[:, 1] * rel[:, 0]  # > 0 on the inner side of each edge
    return float(-np.min(inside))


def pick_scene(
    plan: PickPlan,
    *,
    finger_radius_m: float = FINGER_RADIUS_M,
    pivot_offset_m: float = 0.0,
    start_gap_rad: float = START_GAP_RAD,
    clearance_m: float = CLEARANCE_M,
) -> PickScene:
    """Place the arm and fingers for ``plan`` (a pick plan); see the module docstring.

    Raises :class:`TippingSimError` for a plan that is not a pick, a pivot
    offset that does not fit between the pivot and finger 1, or a start gap
    that puts the second finger inside the object or under the table.
    """
    if plan.task != "pick":
        raise TippingSimError(f"the scene is built from a pick plan, got a {plan.task} plan")
    r_f = check_positive(finger_radius_m, name="finger radius", unit="m")
    gap = float(start_gap_rad)
    if not (math.isfinite(gap) and 0.0 <= gap < math.pi / 2):
        raise TippingSimError(f"start gap must be in [0, π/2) rad, got {start_gap_rad!r}")
    d = float(pivot_offset_m)
    if not (math.isfinite(d) and d >= 0.0):
        raise TippingSimError(
            f"pivot offset must be a finite number >= 0 m, got {pivot_offset_m!r}"
        )
    obj, poly = plan.obj, plan.obj.polygon
    n1, n2 = poly.inward_normals[plan.edges[0]], poly.inward_normals[plan.edges[1]]
    c = float(clearance_m)
    if not (math.isfinite(c) and 0.0 <= c < r_f):
        raise TippingSimError(f"finger clearance must be in [0, {r_f:g}) m, got {clearance_m!r}")
    centres = {"C1": plan.q - (r_f + c) * n1, "C2": plan.r - r_f * n2}
    if plan.r_prime is not None:
        centres["C2'"] = plan.r_prime - r_f * n2
    pose0 = np.asarray(plan.steps[0].pose, dtype=np.float64)
    c1 = _world(centres["C1"], pose0)
    c2 = _world(centres["C2"], pose0)
    pivot = np.asarray(plan.ops[0].pivot, dtype=np.float64)
    reach = float(np.linalg.norm(c1 - pivot))
    if d >= reach - 1e-3:
        raise TippingSimError(
            f"pivot offset {d:.4g} m must be less than the pivot-to-finger distance "
            f"{reach:.4g} m minus 1 mm"
        )
    base = pivot + d * _unit(c1 - pivot)
    spacing = c2 - c1
    delta_c = float(np.linalg.norm(spacing))
    start2 = c1 + rot2(-gap) @ spacing
    local2 = rot2(-float(pose0[2])) @ (start2 - pose0[:2])
    if _clearance(plan, local2) < r_f * (1.0 - 1e-6) or start2[1] < r_f:
        raise TippingSimError(
            f"a start gap of {gap:.3g} rad puts the second finger inside the object or the "
            "table; use a smaller gap"
        )
    zero1 = math.atan2(float(c1[1] - base[1]), float(c1[0] - base[0]))
    # fingers_ee (0, 0), (0, −δ): finger 2 lies along ψ − π/2 from the hinge.
    zero2 = math.atan2(float(spacing[1]), float(spacing[0])) - gap + math.pi / 2
    geometry = ArmGeometry(
        link_a_m=float(np.linalg.norm(c1 - base)),
        link_b_m=LINK_B_M,
        zero_m1_rad=zero1,
        zero_m2_rad=zero2,
        fingers_ee=((0.0, 0.0), (0.0, -delta_c)),
        base=(float(base[0]), float(base[1])),
    )
    layout = Layout(
        obj=obj,
        geometry=geometry,
        object_pose=(float(pose0[0]), float(pose0[1]), float(pose0[2])),
        finger_radius_m=r_f,
        mu=plan.mu,
        mu_ground=plan.mu_ground,
    )
    lift_grasp = plan.ops[-1].grasp_to
    weight = obj.weight
    v0 = poly.vertices[plan.pivots[0]]
    tip_moment = weight * abs(float(obj.com[0] - v0[0]))
    lift_sign = 1.0 if math.cos(zero1 + plan.theta_end) > 0 else -1.0
    scene = PickScene(
        plan=plan,
        layout=layout,
        centres=centres,
        pivot=pivot,
        pivot_offset_m=d,
        start_gap_rad=gap,
        lift_sign=lift_sign,
        lift_grasp=lift_grasp,
        weight_n=weight,
        tip_moment_nm=tip_moment,
        hold_moment_nm=0.0,
        lift_window=(plan.theta_end, plan.theta_end),
        clearance_m=c,
        final_regrasp=final_regrasp_direction(plan),
    )
    scene = replace(
        scene,
        hold_moment_nm=scene.axis_moment(plan.theta_end),
        lift_window=(_lift_start(plan), plan.theta_end),
    )
    pose, theta = _lifted(scene)
    com = rot2(pose[2]) @ obj.com + np.asarray(pose[:2])
    moment = weight * abs(float(com[0]) - geometry.base[0])
    return replace(scene, place_pose=pose, place_theta=theta, lifted_moment_nm=moment)


def _lifted(scene: PickScene) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """The pick's ideal end: the arm turned θ_end about its axis and raised by
    ``LIFT_TRAVEL_RAD`` of M1, the object at θ_end held on finger 1 (C1) and the lift
    finger. With the axis on the pivot this is the plan's lift start raised; with an
    offset the object sits where the arm's fingers are (the plan's C1 turned about P
    is not on the arm's circle)."""
    plan, g = scene.plan, scene.geometry
    th_end = plan.theta_end
    rot = rot2(th_end)
    c1_obj, c2_obj = scene.centres["C1"], scene.centres[scene.lift_grasp]
    d2 = rot @ (c2_obj - c1_obj)
    th2 = near_angle(math.atan2(d2[1], d2[0]) + math.pi / 2 - g.zero_m2_rad, 0.0)
    th1 = th_end + scene.lift_sign * LIFT_TRAVEL_RAD
    phi1 = th1 + g.zero_m1_rad
    hinge = np.array(
        [g.base[0] + g.link_a_m * math.cos(phi1), g.base[1] + g.link_a_m * math.sin(phi1)]
    )
    # held: the object rests on finger 1, so the start clearance is closed
    n1 = rot @ plan.obj.polygon.inward_normals[plan.edges[0]]
    xy = hinge - rot @ c1_obj - scene.clearance_m * n1
    return (float(xy[0]), float(xy[1]), float(th_end)), (th1, th2)


def final_regrasp_direction(plan: PickPlan) -> str | None:
    """``"ccw"``/``"cw"``: how the plan's regrasp right before the lift turns the second
    finger about C1 (from the plan's sampled arc), or None when the lift follows a tip."""
    if len(plan.ops) < 2 or plan.ops[-2].kind != "regrasp":
        return None
    op = plan.ops[-2]
    fingers = [plan.steps[k].fingers for k in range(op.step_start, op.step_stop)]
    angles = np.unwrap([math.atan2(f[1, 1] - f[0, 1], f[1, 0] - f[0, 0]) for f in fingers])
    return "ccw" if angles[-1] >= angles[0] else "cw"


def near_angle(angle: float, ref: float) -> float:
    """``angle`` plus a multiple of 2π, within π of ``ref``."""
    return ref + (angle - ref + math.pi) % (2.0 * math.pi) - math.pi


def _lift_start(plan: PickPlan) -> float:
    """Smallest θ ≤ θ_end from which C1 and the lift finger alone hold the object up to θ_end."""
    lo = lift_arc(plan)[0]
    return plan.theta_end if math.isnan(lo) else min(lo, plan.theta_end)


def sim_actions(scene: PickScene) -> ArmActions:
    """The thesis' four motions for this arm: regrasp = M2 alone (finger 1 on the hinge),
    tip = both motors, lift = M1 alone in the direction that raises the fingers."""
    v = ArmCommand.velocity
    s = scene.lift_sign
    return ArmActions(
        regrasp_ccw=v(0.0, REGRASP_RAD_S, label="regrasp CCW"),
        regrasp_cw=v(0.0, -REGRASP_RAD_S, label="regrasp CW"),
        tip_ccw=v(TIP_RAD_S, TIP_RAD_S, label="tip CCW"),
        tip_cw=v(-TIP_RAD_S, -TIP_RAD_S, label="tip CW"),
        lift=v(s * LIFT_RAD_S, 0.0, label="lift"),
        lower=v(-s * LIFT_RAD_S, 0.0, label="lower"),
        hold=v(0.0, 0.0, label="hold"),
    )


@dataclass(frozen=True)
class GuardLevels:
    """The calibrated torque levels (N·m) behind :func:`sim_pick_config`."""

    contact_nm: float
    balance_nm: float
    lift_nm: float
    drop_nm: float
    tip_limit_rad: float
    lift_gate_rad: float = 0.0


def guard_levels(scene: PickScene) -> GuardLevels:
    """Torque levels for the guards of this scene (docs/sim2d-tipping.md, "Guards").

    * contact (A0, A1, C0): the second finger presses with ``CONTACT_FRACTION``
      of the weight, ``0.25·W·δ``;
    * balance (B0): ``BALANCE_FRACTION`` of the tipping moment at θ = 0;
    * lift (B1): a reading ``DESIGN_ERROR`` low of the weight's axis moment late
      in the lift window (at ``θ_L + 0.85 w``, w its width), so that even an
      under-reading arm fires before θ_end;
    * drop (D0): 30 % of the axis moment at θ_end;
    * tip limit (X0 and B1's angle bound): π/2 (eq. 4.2.4), or θ_end + 0.1 rad
      for objects that roll further;
    * lift gate (B1's lower angle bound, not in the thesis): the middle of the
      lift window. Near θ_end the weight's axis moment is flat, so for tall
      objects no torque level tells the window apart within ±20 %.
    """
    lo, hi = scene.lift_window
    width = max(hi - lo, 0.0)
    lift = (1.0 - DESIGN_ERROR) * scene.axis_moment(lo + 0.85 * width)
    return GuardLevels(
        contact_nm=CONTACT_FRACTION * scene.weight_n * scene.delta_m,
        balance_nm=BALANCE_FRACTION * scene.tip_moment_nm,
        lift_nm=lift,
        drop_nm=0.3 * scene.hold_moment_nm,
        tip_limit_rad=max(math.pi / 2, scene.plan.theta_end + 0.1),
        lift_gate_rad=lo + LIFT_GATE_FRACTION * width,
    )


def _g(name: str, equation: str, *conds: Condition) -> Guard:
    return Guard(name, tuple(conds), equation)


def sim_pick_config(scene: PickScene) -> PickConfig:
    """The pick machine (Fig. 4.8) with guards calibrated to ``scene``.

    Same states, edges, dwell and arming as :class:`twin.pick_fsm.PickConfig`;
    the comparisons follow the signs of ``τ = −Jᵀ f`` for this arm:

    =====  ===========================================  =========================
    guard  sim condition                                thesis
    =====  ===========================================  =========================
    A0     τ_M2 > contact ∧ θ_M1 = 0 ± 0.02             τ_M2 > 0.12 ∧ θ_M1 = 0
    A1     τ_M2 > contact ∧ θ_M1 > 0.02                 τ_M2 > 0.12 ∧ θ_M1 > 0
    B0     τ_excess < −balance (CoM just past P)        τ_excess < 0.04
    C0     τ_M2 < −contact (finger 2 pushes CW)         τ_M2 > 0.085
    B1     τ_excess < −lift ∧ θ_M1 < tip limit          τ_excess > 0.35 ∧ θ_M1 < π/2
    D0     τ_excess > −drop (the held load is gone)     τ_M2 < 0.06
    =====  ===========================================  =========================
    """
    lv = guard_levels(scene)
    tol = THETA_ZERO_TOL_RAD
    contact = Condition("tau_m2", ">", lv.contact_nm)
    return PickConfig(
        a0=_g("A0", "4.2.1", contact, Condition("theta_m1", "==", 0.0, tol)),
        a1=_g("A1", "4.2.2", contact, Condition("theta_m1", ">", tol)),
        b0=_g("B0", "4.2.3", Condition("tau_excess", "<", -lv.balance_nm)),
        c0=_g("C0", "4.2.5", Condition("tau_m2", "<", -lv.contact_nm)),
        b1=_g(
            "B1",
            "4.2.4",
            Condition("tau_excess", "<", -lv.lift_nm),
            Condition("theta_m1", ">=", lv.lift_gate_rad),
            Condition("theta_m1", "<", lv.tip_limit_rad),
        ),
        d0=_g("D0", "4.2.6", Condition("tau_excess", ">", -lv.drop_nm)),
        lifted=GUARD_LIFTED,
        over_rotation=Guard("X0", (Condition("theta_m1", ">=", lv.tip_limit_rad),)),
        arming={"tip_1": ARM_AFTER_TRAVEL},
        actions=sim_actions(scene),
        final_regrasp=_final_regrasp(scene, lv),
    )  # fmt: skip


def _final_regrasp(scene: PickScene, lv: GuardLevels) -> FinalRegrasp | None:
    """The plan's regrasp before the lift (not in Fig. 4.8; docs/sim2d-tipping.md)."""
    if scene.final_regrasp is None:
        return None
    landed = Condition("theta_m1", ">=", scene.plan.theta_end - THETA_ZERO_TOL_RAD)
    ccw = scene.final_regrasp == "ccw"
    contact = Condition("tau_m2", ">" if ccw else "<", lv.contact_nm if ccw else -lv.contact_nm)
    return FinalRegrasp(
        landed=_g("E0", "", landed),
        contact=_g("A2", "4.2.1", contact),
        direction="ccw" if ccw else "cw",
    )


def theta_star(scene: PickScene) -> float | None:
    """θ* (rad): where the plan's first regrasp turns the grasp, the CoM over the pivot
    (§4.1.2); None for a plan with no regrasp."""
    op = next((op for op in scene.plan.ops if op.kind == "regrasp"), None)
    return None if op is None else float(op.theta_start)


def place_levels(scene: PickScene) -> tuple[float, float, float]:
    """B0's band, B0's gate angle and A1's contact level of :func:`sim_place_config`.

    * band (N·m): ``W·|CoM − P|·PLACE_BALANCE_MARGIN_RAD`` — the fingers' moment
      about the axis ``PLACE_BALANCE_MARGIN_RAD`` before θ* (at θ* the CoM is
      over P, so the weight's moment about P changes by ``W·|CoM − P|`` per rad);
    * gate (rad): θ* + ``PLACE_GATE_RAD`` (the tip limit for a plan with no regrasp);
    * A1 (N·m): ``A1_PLACE_FRACTION`` of the weight's moment about C1 at θ*, the
      push at which the second finger landing on C2 starts turning the object
      about C1 (it leans on C1, its corner free to lift or slide), or the
      contact level if that is lower.
    """
    lv = guard_levels(scene)
    obj = scene.plan.obj
    v = obj.polygon.vertices[scene.plan.pivots[0]]
    band = scene.weight_n * float(np.linalg.norm(obj.com - v)) * PLACE_BALANCE_MARGIN_RAD
    star = theta_star(scene)
    if star is None:
        return band, lv.tip_limit_rad, lv.contact_nm
    arm_c1 = rot2(star) @ (obj.com - scene.centres["C1"])  # CoM from C1 at θ*
    a1 = min(lv.contact_nm, A1_PLACE_FRACTION * scene.weight_n * abs(float(arm_c1[0])))
    return band, star + PLACE_GATE_RAD, a1


def sim_place_config(scene: PickScene) -> PlaceConfig:
    """The place machine (Fig. 4.11, the pick reversed) calibrated to ``scene``.

    docs/sim2d-tipping.md ("Place") has the reasons; levels from :func:`place_levels`.

    * D̄0: the held load on the axis (``lifted_moment_nm``) has fallen by half.
    * ``regrasp_back`` (not in Fig. 4.11), when the pick regrasped before the
      lift: turn the second finger back from C2 to C2' about C1; it ends on C0's
      contact (eq. 4.2.5) with the turn's sign.
    * B0 (first tip-back): the mean of the last ``PLACE_MEAN_WINDOW`` torque
      sums within the band of zero (the squeeze of C1, C2' and the table loads
      M1 and M2 oppositely, each with its own noise), and θ_M1 within the gate
      above the plan's θ* (not in the thesis, like the pick's B1 gate).
    * A1: the second finger presses on C2 with a fraction of the weight's
      moment about C1 (eq. 4.2.2's contact, scaled), θ_M1 > 0.
    * E0 (second tip-back, replacing B0's landing; not in the thesis): θ_M1 ≤ 0,
      the arm back at the pick's start angle, the object on its base.
    * With the axis off the pivot θ_M1 is not the object's angle: B0 and E0 read it
      from θ_M2 instead (:func:`sim2d.tipping_place.offset_place_guards`).
    * D0: the release swing reads less than a quarter of the contact level on
      M2 (eq. 4.2.6), armed after the 0.15 rad swing.
    """
    lv = guard_levels(scene)
    tol = THETA_ZERO_TOL_RAD
    band, gate, a1 = place_levels(scene)
    back = None
    if scene.final_regrasp is not None:  # the pick's turn C2' -> C2, reversed
        cw = scene.final_regrasp == "ccw"
        contact = Condition("tau_m2", "<" if cw else ">", -lv.contact_nm if cw else lv.contact_nm)
        back = RegraspBack(contact=_g("C0", "4.2.5", contact), direction="cw" if cw else "ccw")
    in_band = Condition("tau_excess_mean", "==", 0.0, band)
    b0 = _g("B0", "4.2.3", in_band, Condition("theta_m1", "<=", gate))
    landed = _g("E0", "", Condition("theta_m1", "<=", 0.0))
    if scene.pivot_offset_m != 0.0 and (star := theta_star(scene)) is not None:
        b0, landed = offset_place_guards(scene, star, lv.balance_nm, PLACE_GATE_RAD)
    return PlaceConfig(
        d0bar=_g("D0bar", "", Condition("tau_excess", ">", -0.5 * scene.lifted_moment_nm)),
        b0=b0,
        a1=_g("A1", "4.2.2", Condition("tau_m2", ">", a1), Condition("theta_m1", ">", tol)),
        d0=_g("D0", "4.2.6", Condition("tau_m2", "<", 0.25 * lv.contact_nm)),
        b0_landed=landed,
        dwell_s={"touchdown": 0.1, "tip_back_1": PLACE_MEAN_WINDOW * SAMPLE_PERIOD_S},
        arming={"regrasp_cw": ARM_AFTER_SWING},
        actions=sim_actions(scene),
        mean_window=PLACE_MEAN_WINDOW,
        regrasp_back=back,
    )
