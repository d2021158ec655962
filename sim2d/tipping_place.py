"""Where the object is during a closed-loop place with the motor axis off the pivot.

With the axis on the pivot P (``pivot_offset_m`` 0) the fingers turn about P
with the object, so θ_M1 reads the object's angle (both motors read 0 at the
pick's start). With the axis a distance d above P, finger 1 (C1, on the arm's
hinge) moves on a circle about the axis, not about the object's pivot corner,
so the object turns at a different rate than M1 and lands where the arm's
fingers put it, not on P (docs/sim2d-tipping.md, "Place start", "Pivot
offsets"). No thesis equation covers this (§4.1.2 only says that with the
axis on the pivot the object tips "with no sliding"); from rigid geometry:

* :func:`landing`: the touchdown lowers the object, at θ_end and riding on the
  fingers (M1 alone turns, so the end-effector only translates), until its
  pivot corner reaches the table: the M1 angle and the corner's x there.
* :func:`finger1_angle` / :func:`theta_m1_at`: the object turned θ about that
  corner (no slip on the table) and touching finger 1 with C1's face (finger 1
  free to slide along it): θ from θ_M1 and back. Finger 1's centre h stays
  ``r_f`` outside the face: with V the corner on the table, v the corner and q
  a point of the face (object frame), n the face's inward normal,
  ``(h − V)·R(θ)n = (q − v)·n − r_f``. Sliding breaks it: a corner that slides
  by s along the table moves V by s, and in a place with the axis off the
  pivot it does slide (7–33 mm in the first tip-back, measured), so the
  guards do not use it.
* :func:`grasp_theta_m2`: the object's angle from θ_M2 when both fingers are
  on their faces (the clamp of C1, C2' and the table): M2 alone sets the
  end-effector's angle, so the object turns with it whatever the axis and the
  corner do. :func:`offset_place_guards` puts B0 and E0 on it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from sim2d.arm_plant import TippingSimError
from twin.arm import ArmGeometry, forward_kinematics
from twin.fsm import Condition, Guard
from twin.geometry import FloatArray, PlanarObject, rot2
from twin.pick_plan import PickPlan

if TYPE_CHECKING:
    from sim2d.tipping_scene import PickScene


def hinge(geometry: ArmGeometry, theta_m1: float) -> FloatArray:
    """Finger 1's centre (the hinge, world, m) at motor angle θ_M1 (M2 does not move it)."""
    return np.asarray(forward_kinematics(geometry, (theta_m1, 0.0)).fingers[0], dtype=np.float64)


def _wrap(angle: float, ref: float) -> float:
    return ref + (angle - ref + math.pi) % (2.0 * math.pi) - math.pi


def landing(
    obj: PlanarObject,
    geometry: ArmGeometry,
    *,
    pivot_vertex: int,
    face: int,
    c1_obj: FloatArray,
    theta_end: float,
    clearance_m: float,
    theta_start: float,
    lower_sign: float,
    step_rad: float = 1e-4,
    max_rad: float = 1.5,
) -> tuple[float, float]:
    """(θ_M1, x) where the touchdown puts the pivot corner on the table.

    The object is at ``theta_end`` resting on finger 1 (its C1 centre ``c1_obj``,
    object frame, less the closed ``clearance_m`` along the face normal) and is
    carried by M1 alone from ``theta_start`` in the direction ``lower_sign``
    (the place start of :func:`sim2d.tipping_scene.pick_scene`). Raises
    :class:`TippingSimError` if the corner does not reach the table within ``max_rad``.
    """
    rot = rot2(theta_end)
    n1 = rot @ obj.polygon.inward_normals[face]
    rel = rot @ (obj.polygon.vertices[pivot_vertex] - c1_obj) - clearance_m * n1

    def height(th1: float) -> float:
        return float((hinge(geometry, th1) + rel)[1])

    a = theta_start
    ya = height(a)
    n = int(max_rad / step_rad)
    for _ in range(n):
        b = a + lower_sign * step_rad
        yb = height(b)
        if ya > 0.0 >= yb:
            for _ in range(60):  # bisection on [a, b]
                m = 0.5 * (a + b)
                if height(m) > 0.0:
                    a = m
                else:
                    b = m
            th = 0.5 * (a + b)
            return th, float((hinge(geometry, th) + rel)[0])
        a, ya = b, yb
    raise TippingSimError("the pivot corner does not reach the table in the touchdown")


def _face_line(
    obj: PlanarObject, pivot_vertex: int, face: int, radius_m: float
) -> tuple[FloatArray, float]:
    """(n, c): the face's inward normal (object frame) and ``(q − v)·n − r_f``, the
    distance finger 1's centre keeps along n from the corner v (module docstring)."""
    poly = obj.polygon
    n = poly.inward_normals[face]
    return n, float((poly.vertices[face] - poly.vertices[pivot_vertex]) @ n) - radius_m


def finger1_angle(
    obj: PlanarObject,
    geometry: ArmGeometry,
    *,
    pivot_vertex: int,
    face: int,
    corner_x: float,
    radius_m: float,
    theta_m1: float,
    ref: float,
) -> float:
    """The object's angle (rad, nearest ``ref``) turned about its corner at
    (``corner_x``, 0) and touching finger 1 at θ_M1 with ``face``; NaN if finger 1 cannot
    touch that face at any angle."""
    n, c = _face_line(obj, pivot_vertex, face, radius_m)
    w = hinge(geometry, theta_m1) - np.array([corner_x, 0.0])
    rw = float(np.linalg.norm(w))
    if rw < abs(c):
        return math.nan
    # w·R(θ)n = |w|·cos(angle(w) − angle(n) − θ) = c
    base = math.atan2(w[1], w[0]) - math.atan2(n[1], n[0])
    da = math.acos(c / rw)
    cands = [_wrap(base - da, ref), _wrap(base + da, ref)]
    return min(cands, key=lambda t: abs(t - ref))


def theta_m1_at(
    obj: PlanarObject,
    geometry: ArmGeometry,
    *,
    pivot_vertex: int,
    face: int,
    corner_x: float,
    radius_m: float,
    theta: float,
    ref: float,
) -> float:
    """θ_M1 (rad, nearest ``ref``) at which finger 1 touches ``face`` of the object turned
    θ about its corner at (``corner_x``, 0); NaN if the hinge's circle misses the face."""
    n, c = _face_line(obj, pivot_vertex, face, radius_m)
    m = rot2(theta) @ n
    base = np.asarray(geometry.base, dtype=np.float64)
    k = (c - float((base - np.array([corner_x, 0.0])) @ m)) / geometry.link_a_m
    if abs(k) > 1.0:
        return math.nan
    # (B − V)·m + a·cos(φ1 − angle(m)) = c, φ1 = θ_M1 + zero1
    am = math.atan2(m[1], m[0])
    da = math.acos(k)
    cands = [_wrap(am - da - geometry.zero_m1_rad, ref), _wrap(am + da - geometry.zero_m1_rad, ref)]
    return min(cands, key=lambda t: abs(t - ref))


def grasp_theta_m2(geometry: ArmGeometry, c1: FloatArray, c2: FloatArray, theta: float) -> float:
    """θ_M2 (rad, within π of 0) with the fingers on the object-frame centres ``c1``
    (finger 1) and ``c2`` (finger 2) of the object turned θ.

    M2 alone sets the end-effector's angle ψ, and finger 2 lies along ψ − π/2
    from finger 1 (``fingers_ee`` of :func:`sim2d.tipping_scene.pick_scene`), so
    ``θ_M2 = angle(R(θ)(c2 − c1)) + π/2 − zero_M2``. With both fingers on their
    faces the object turns with ψ wherever the axis is; for parallel faces (a box)
    this holds while the fingers slide along them."""
    d = rot2(theta) @ (np.asarray(c2) - np.asarray(c1))
    return _wrap(math.atan2(d[1], d[0]) + math.pi / 2 - geometry.zero_m2_rad, 0.0)


def tip_grasps(plan: PickPlan) -> tuple[str, str]:
    """The second finger's grasps of the place's two tip-backs: (tip_back_1, tip_back_2) =
    (the pick's last tip's grasp, its first tip's grasp), e.g. ``("C2'", "C2")``."""
    tips = [op.grasp_to for op in plan.ops if op.kind.startswith("tip")]
    return tips[-1], tips[0]


def offset_place_guards(
    scene: PickScene, star: float, free_nm: float, margin_rad: float
) -> tuple[Guard, Guard]:
    """B0 and E0 of :func:`sim2d.tipping_scene.sim_place_config` for a scene with the
    motor axis off the pivot (docs/sim2d-tipping.md, "Pivot offsets").

    * B0: θ_M2 at or below its value with the object at θ* + ``margin_rad`` in the
      grasp of the first tip-back (:func:`grasp_theta_m2`). C1, C2' and the table clamp
      the object all the way down, so it turns with the end-effector; its pivot corner
      slides. The torque band is dropped: in the clamp the sum reads the squeeze.
    * E0: θ_M2 at or below its value with the object upright in the second tip-back's
      grasp (the pick's A0 pose), and ``|τ_M1| ≤ free_nm``: the object leans on neither
      finger (``τ_M1 = (H − base) × Σ f``, f the fingers' forces on the object, is
      loaded by a lean on either). Past θ* the object falls onto finger 2 and rides on
      it alone, some degrees short of the clamp's angle; the release waits until it
      stands. The readings' noise is a fraction of the load, so an unloaded M1 reads 0.
    """
    plan, g = scene.plan, scene.geometry
    poly = plan.obj.polygon
    n1 = poly.inward_normals[plan.edges[0]]
    c1 = scene.centres["C1"] + scene.clearance_m * n1  # touching: the start gap closed
    first, second = tip_grasps(plan)
    b0_level = grasp_theta_m2(g, c1, scene.centres[first], star + margin_rad)
    e0_level = grasp_theta_m2(g, c1, scene.centres[second], 0.0)
    free = Condition("tau_m1", "==", 0.0, free_nm)
    b0 = Guard("B0", (Condition("theta_m2", "<=", b0_level),), "4.2.3")
    e0 = Guard("E0", (Condition("theta_m2", "<=", e0_level), free))
    return b0, e0
