"""What :class:`sim2d.world.World` reports about contacts, and the callback readout.

:class:`ContactReading` is one pair's contact in a step. :func:`post_solve` is
``World._post_solve``, the ``post_solve`` callback of ``readout="callbacks"``
(the reference readout) that sums each pair's impulses and contact geometry
over the substeps; the batched readout fills the same per-pair sums from
:mod:`sim2d.world_log`. :func:`readings` turns those sums into the step's
:class:`ContactReading` values (:meth:`World.contacts`) and :func:`net_force`
adds them up for one pair of parts or bodies (:meth:`World.force_on`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pymunk

from twin.geometry import FloatArray

if TYPE_CHECKING:
    from sim2d.world import World


@dataclass(frozen=True)
class ContactReading:
    """Contact between two named parts during the last step (force on ``a`` by ``b``).

    ``point`` (2,) the mean contact point (world), ``normal`` (2,) the unit normal
    pointing from ``b`` into ``a``, ``force`` (2,) the force on ``a`` (N).
    """

    a: str
    b: str
    point: FloatArray
    normal: FloatArray
    force: FloatArray


def post_solve(world: World, arb: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
    """``World._post_solve``: add one arbiter's impulse (and geometry) to its pair's sums.

    ``world._acc`` per label pair: [impulse x, y, point x, y, normal x, y, point reads].
    """
    sa, sb = arb.shapes
    key = (world._label[sa], world._label[sb])
    acc = world._acc.get(key)
    if acc is None:
        acc = world._acc[key] = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0]
    imp = arb.total_impulse
    acc[0] += imp.x
    acc[1] += imp.y
    # Contact geometry is read once per step (last substep, or the first
    # substep the pair touches): it is the costly part of the callback.
    if world._last_substep or acc[6] == 0:
        cps = arb.contact_point_set
        pts = cps.points
        n = len(pts)
        if n:
            px = sum(p.point_a.x + p.point_b.x for p in pts) / (2 * n)
            py = sum(p.point_a.y + p.point_b.y for p in pts) / (2 * n)
            if acc[6] and world._last_substep:  # keep the end-of-step geometry
                acc[2:7] = [0.0, 0.0, 0.0, 0.0, 0]
            acc[2] += px
            acc[3] += py
            acc[4] += cps.normal.x
            acc[5] += cps.normal.y
            acc[6] += 1


def readings(
    acc: dict[tuple[str, str], list[float]], dt: float, substeps: int
) -> list[ContactReading]:
    """The step's contacts from the per-pair sums ``acc``, sorted by pair (substep mean force)."""
    out: list[ContactReading] = []
    h = dt / substeps
    ns = substeps
    for (la, lb), sums in sorted(acc.items()):
        hits = sums[6]
        if hits == 0:
            continue
        # pymunk's normal points from shape a to shape b; total_impulse is the
        # impulse applied to shape a (checked: a box at rest pushes the table down).
        force = np.array([sums[0], sums[1]]) / (h * ns)
        normal = -np.array([sums[4], sums[5]])
        normal /= max(float(np.hypot(normal[0], normal[1])), 1e-300)
        point = np.array([sums[2], sums[3]]) / hits
        out.append(ContactReading(a=la, b=lb, point=point, normal=normal, force=force))
    return out


def net_force(contacts: list[ContactReading], part: str, by: str) -> FloatArray:
    """Total force (2,) on part/body ``part`` from part/body ``by`` among ``contacts``."""
    total = np.zeros(2)
    for c in contacts:
        a_match = c.a == part or c.a.split("/")[0] == part
        b_match = c.b == by or c.b.split("/")[0] == by
        if a_match and b_match:
            total += c.force
        elif (c.b == part or c.b.split("/")[0] == part) and (c.a == by or c.a.split("/")[0] == by):
            total -= c.force
    return total
