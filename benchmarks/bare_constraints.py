"""Joints and friction callbacks of the bare world (benchmarks/bare_world.py).

* :func:`copy_constraint` / :func:`make_constraint`: a pymunk constraint as a
  plain dict (class, constructor arguments, the common settings) and back,
  exactly (the stored floats, not recomputed ones: a ``PivotJoint`` made from
  one world point is copied by its two local anchors).
* :func:`watch_pre_solve`: wraps the ``pre_solve`` callbacks of a space's
  collision handlers during the capture run and records, per handler and per
  shape pair, the friction the arbiter has after the twin's callback, and
  whether the callback changed it (pymunk's default is the product of the two
  shapes' frictions).
* :func:`add_pair_friction`: for the handlers whose callback did change the
  friction, a ``pre_solve`` in the bare world that sets the same per-pair
  friction (one dict lookup per pair and substep, as the twin's own
  callback). Handlers whose callbacks never changed it get none: there the
  shapes' friction products already are the twin's μ.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pymunk

#: Constructor arguments after (a, b) of each constraint class the copy knows.
PARAMS: dict[type, tuple[str, ...]] = {
    pymunk.PivotJoint: ("anchor_a", "anchor_b"),
    pymunk.PinJoint: ("anchor_a", "anchor_b"),
    pymunk.SlideJoint: ("anchor_a", "anchor_b", "min", "max"),
    pymunk.GrooveJoint: ("groove_a", "groove_b", "anchor_b"),
    pymunk.DampedSpring: ("anchor_a", "anchor_b", "rest_length", "stiffness", "damping"),
    pymunk.DampedRotarySpring: ("rest_angle", "stiffness", "damping"),
    pymunk.RotaryLimitJoint: ("min", "max"),
    pymunk.GearJoint: ("phase", "ratio"),
    pymunk.SimpleMotor: ("rate",),
}


def _plain(v: Any) -> Any:
    return tuple(v) if isinstance(v, pymunk.Vec2d) else v


def copy_constraint(
    c: pymunk.Constraint, index: dict[pymunk.Body, int], static: pymunk.Body
) -> dict[str, Any]:
    """``c`` as a dict; ``index`` numbers the space's bodies (``static``: the space's own)."""
    names = PARAMS.get(type(c))
    custom = (
        c.pre_solve,
        c.post_solve,
        getattr(c, "_force_func", None),
        getattr(c, "_torque_func", None),
    )
    if names is None or any(f is not None for f in custom):
        raise TypeError(f"the bare world cannot copy constraint {c!r} (class or callbacks)")

    def body(b: pymunk.Body) -> int | None:
        if b is static:
            return None
        if b not in index:
            raise TypeError(f"constraint {c!r} joins a body the copy does not have")
        return index[b]

    return {
        "cls": type(c),
        "args": tuple(_plain(getattr(c, n)) for n in names),
        "a": body(c.a),
        "b": body(c.b),
        "max_force": c.max_force,
        "error_bias": c.error_bias,
        "max_bias": c.max_bias,
        "collide_bodies": c.collide_bodies,
    }


def make_constraint(
    j: dict[str, Any], static: pymunk.Body, bodies: list[pymunk.Body]
) -> pymunk.Constraint:
    """The constraint of a :func:`copy_constraint` dict between the bare world's bodies."""
    a = static if j["a"] is None else bodies[j["a"]]
    b = static if j["b"] is None else bodies[j["b"]]
    c: pymunk.Constraint = j["cls"](a, b, *j["args"])
    c.max_force, c.error_bias, c.max_bias = j["max_force"], j["error_bias"], j["max_bias"]
    c.collide_bodies = j["collide_bodies"]
    return c


class FrictionWatch:
    """What the twin's ``pre_solve`` callbacks did to the arbiters' friction."""

    def __init__(self) -> None:
        self.calls = 0  # callback calls
        self.changed = 0  # calls after which the friction was not the shapes' product
        self.handlers: list[tuple[int | None, int | None]] = []  # keys with a Python pre_solve
        #: handler key → {(shape index a, shape index b): friction after the callback}
        self.mu: dict[tuple[int | None, int | None], dict[tuple[int, int], float]] = {}
        self.changed_keys: set[tuple[int | None, int | None]] = set()
        self.ambiguous = False  # one pair got two different μ
        self.late = False  # a pre_solve set after the first substep (not watched)

    def describe(self) -> str:
        """One line for the bench output."""
        if not self.handlers:
            return "the twin has no Python pre_solve callbacks"
        head = f"the twin's pre_solve callbacks ({len(self.handlers)} handlers) ran {self.calls}×"
        if not self.changed_keys:
            return (
                f"{head} and never changed μ (the shapes' friction products cover every pair "
                f"that touched): the bare world has no callbacks"
            )
        pairs = sum(len(self.mu[k]) for k in self.changed_keys)
        return (
            f"{head} and set μ ≠ the shapes' product {self.changed}×: the bare world sets the "
            f"same per-pair μ in its own pre_solve ({pairs} shape pairs; part of the physics)"
        )


def watch_pre_solve(
    space: pymunk.Space, shape_index: dict[pymunk.Shape, int], watch: FrictionWatch
) -> Callable[[], None]:
    """Wrap the Python ``pre_solve`` of every handler of ``space``; returns the undo."""
    undo: list[tuple[Any, Any]] = []
    for key, h in getattr(space, "_handlers", {}).items():
        inner = h._pre_solve
        if inner is None:
            continue
        watch.handlers.append(key)
        table = watch.mu.setdefault(key, {})

        def pre_solve(
            arb: pymunk.Arbiter,
            sp: pymunk.Space,
            data: Any,
            inner: Any = inner,
            key: Any = key,
            table: Any = table,
        ) -> None:
            before = arb.friction
            inner(arb, sp, data)
            mu = arb.friction
            sa, sb = arb.shapes
            pair = (shape_index[sa], shape_index[sb])
            watch.calls += 1
            if mu != before:
                watch.changed += 1
                watch.changed_keys.add(key)
            old = table.setdefault(pair, mu)
            watch.ambiguous |= old != mu

        h._pre_solve = pre_solve
        undo.append((h, inner))

    def restore() -> None:
        for h, inner in undo:
            h._pre_solve = inner
        known = {id(h) for h, _ in undo}
        watch.late = any(
            h._pre_solve is not None and id(h) not in known
            for h in getattr(space, "_handlers", {}).values()
        )

    return restore


def add_pair_friction(space: pymunk.Space, shapes: list[pymunk.Shape], watch: FrictionWatch) -> int:
    """Give ``space`` (the bare world, ``shapes`` in the copy's order) the twin's per-pair μ.

    Only for the handlers whose callbacks changed μ; returns how many handlers it set.
    """
    index = {s: i for i, s in enumerate(shapes)}
    for key in watch.changed_keys:
        table = watch.mu[key]

        def pre_solve(arb: pymunk.Arbiter, sp: pymunk.Space, data: Any, table: Any = table) -> None:
            sa, sb = arb.shapes
            mu = table.get((index[sa], index[sb]))
            if mu is not None:
                arb.friction = mu

        space.on_collision(key[0], key[1], pre_solve=pre_solve)
    return len(watch.changed_keys)
