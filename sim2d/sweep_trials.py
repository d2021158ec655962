"""Single trials of ``twin sweep``: each a pure function of (:class:`TrialSpec`, seed).

A trial spec is a task (``serpentine``, ``pick``, ``dynamic``) and a small,
sorted tuple of JSON values (numbers and names); :func:`run_trial` runs one
simulated trial and returns a :class:`TrialResult`. Both are frozen and made
of plain values, so the stdlib process pool and Dask can ship them to other
processes (as pickled transport, never written to a file). The seed drives
every random draw of a trial; the same (spec, seed) gives the same result in
any process.

Parameters per task (:data:`PARAMS`; units SI, names as in the CLI):

* ``serpentine`` (:func:`sim2d.serpentine.simulate_grasp`): ``object`` (a
  round library object) or ``radius``; ``mu``, ``mass``, ``position`` (A/B/C)
  or ``x``; a second cylinder ``object2`` or ``radius2`` with ``mu2``,
  ``mass2``, ``x2``; ``mu_table``; ``torque_noise`` (σ, N·m) and
  ``force_noise`` (σ, N) on the sensors; ``placement`` (m): the cylinders'
  x is shifted by a uniform draw in ±placement; ``push_x``/``push_y`` (N)
  after the halt; ``duration`` (s).
* ``pick`` (:func:`sim2d.tipping.simulate`, closed loop): ``object``
  (``NAME@VARIANT`` allowed); ``surface`` and ``end_effector`` (library names;
  default: the object's first Table 4.1 dd-arm pick row); ``mu`` (fingers),
  ``mu_ground``, ``mass``, ``com_offset`` (m, along the object's x),
  ``torque_noise`` (± fraction, §4.2.1, default 0.2), ``torque_bias``,
  ``torque_filter`` (s, default 0.01 as ``twin sim pick``),
  ``pivot_offset`` (m: the initial placement of the motor axis from the
  pivot, §4.2.1's 5-35 mm), ``delta`` (m), ``max_time`` (s).
* ``dynamic`` (:func:`sim2d.dynamic.simulate_dynamic_pick`): ``object``,
  ``p1``/``p2`` (``"x,y"`` on two edges, object frame), ``mu`` (P1),
  ``mu_ground``, ``mass``, ``com_offset``, ``h0_scale``, ``duration`` (the
  lift, s), ``settle`` (s), ``mu_spread``: μ at P1 and μ_s drawn uniformly in
  μ·[1 − S, 1 + S] from the seed.

A trial succeeds when its outcome is ``held`` (every object, for a pair).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Literal

import numpy as np

from twin.errors import TwinInputError

Task = Literal["serpentine", "pick", "dynamic"]
TASKS: tuple[Task, ...] = ("serpentine", "pick", "dynamic")
#: A parameter value: a number or a name (JSON scalars).
Param = float | int | str


class SweepError(TwinInputError):
    """A sweep or trial set up with unknown parameters or unusable values."""


@dataclass(frozen=True)
class ParamDef:
    """A trial parameter: ``kind`` is ``"number"`` or ``"name"``; ``unit`` and doc for help."""

    kind: Literal["number", "name"]
    unit: str
    doc: str


def _n(unit: str, doc: str) -> ParamDef:
    return ParamDef("number", unit, doc)


def _s(doc: str) -> ParamDef:
    return ParamDef("name", "", doc)


#: The parameters each task takes.
PARAMS: dict[str, dict[str, ParamDef]] = {
    "serpentine": {
        "object": _s("round library object (Table 6.x)"),
        "radius": _n("m", "cylinder radius (instead of object)"),
        "mu": _n("", "object-link/palm friction (default: the library's)"),
        "mass": _n("kg", "cylinder mass"),
        "position": _s("palm position A, B or C (Fig. 6.7; default B)"),
        "x": _n("m", "centre along the palm (instead of position)"),
        "object2": _s("a second round library object"),
        "radius2": _n("m", "a second cylinder's radius"),
        "mu2": _n("", "second cylinder's friction"),
        "mass2": _n("kg", "second cylinder's mass"),
        "x2": _n("m", "second centre along the palm (default: 10 mm beyond)"),
        "mu_table": _n("", "object-table friction (0.3)"),
        "torque_noise": _n("N·m", "σ of the sensed-torque noise"),
        "force_noise": _n("N", "σ of the sensed link-force noise"),
        "placement": _n("m", "uniform ± jitter of the cylinders' x, per trial"),
        "push_x": _n("N", "push on every cylinder after the halt, x"),
        "push_y": _n("N", "push on every cylinder after the halt, y"),
        "duration": _n("s", "time limit (10)"),
    },
    "pick": {
        "object": _s("library object (Table 4.1), NAME@VARIANT allowed"),
        "surface": _s("support surface (default: the object's first pick row)"),
        "end_effector": _s("end-effector (default: the object's first pick row)"),
        "mu": _n("", "finger friction (default: the end-effector's)"),
        "mu_ground": _n("", "table friction (default: the surface's)"),
        "mass": _n("kg", "object mass (inertia scales with it)"),
        "com_offset": _n("m", "CoM shift along the object's x"),
        "torque_noise": _n("", "± fraction of torque reading error (0.2, §4.2.1)"),
        "torque_bias": _n("", "torque reading bias fraction (0)"),
        "torque_filter": _n("s", "torque low-pass time constant (0.01, as twin sim pick)"),
        "pivot_offset": _n("m", "motor axis from the pivot: the arm's initial placement"),
        "delta": _n("m", "finger spacing (default: the end-effector's)"),
        "max_time": _n("s", "time limit (40)"),
    },
    "dynamic": {
        "object": _s("library object (Table 5.1)"),
        "p1": _s("contact P1 'x,y' on an edge (object frame, m)"),
        "p2": _s("contact P2 'x,y' on another edge"),
        "mu": _n("", "friction at P1 (0.4)"),
        "mu_ground": _n("", "table friction (default mu)"),
        "mass": _n("kg", "object mass"),
        "com_offset": _n("m", "CoM shift along the object's x"),
        "h0_scale": _n("", "lift acceleration h0 = K·h0_min (1.2)"),
        "duration": _n("s", "wrist quintic duration (default: the planner's choice)"),
        "settle": _n("s", "hold at the end (0.5)"),
        "mu_spread": _n("", "μ drawn in μ·[1−S, 1+S] per trial (0)"),
    },
}
#: Parameters a task needs.
REQUIRED: dict[str, tuple[str, ...]] = {"pick": ("object",), "dynamic": ("object", "p1", "p2")}


@dataclass(frozen=True)
class TrialSpec:
    """One task and its parameters, sorted by name (JSON scalars only)."""

    task: Task
    params: tuple[tuple[str, Param], ...] = ()

    @classmethod
    def make(cls, task: str, params: dict[str, Param]) -> TrialSpec:
        """Validate names and kinds against :data:`PARAMS` and build the spec."""
        if task not in TASKS:
            raise SweepError(f"task must be one of {', '.join(TASKS)}, got {task!r}")
        defs = PARAMS[task]
        for name, value in params.items():
            if name not in defs:
                raise SweepError(
                    f"{task} trials take no parameter {name!r}; they take {', '.join(defs)}"
                )
            if defs[name].kind == "number":
                ok = isinstance(value, int | float) and not isinstance(value, bool)
                if not ok or not math.isfinite(float(value)):
                    raise SweepError(f"{task} parameter {name} must be a number, got {value!r}")
            elif not isinstance(value, str) or not value:
                raise SweepError(f"{task} parameter {name} must be a name, got {value!r}")
        for name in REQUIRED.get(task, ()):
            if name not in params:
                raise SweepError(f"{task} trials need the parameter {name!r}")
        return cls(task, tuple(sorted(params.items())))  # type: ignore[arg-type]

    def get(self, name: str, default: Any = None) -> Any:
        """The value of parameter ``name`` (``default`` if not set)."""
        return dict(self.params).get(name, default)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form: ``{"task": ..., "params": {...}}``."""
        return {"task": self.task, "params": dict(self.params)}


@dataclass(frozen=True)
class TrialResult:
    """A trial's outcome: ``success`` (outcome ``held``), simulated ``duration_s``."""

    outcome: str
    success: bool
    duration_s: float
    #: Host seconds the trial took (not part of equality: runs are deterministic).
    wall_s: float = field(default=0.0, compare=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form."""
        return {"outcome": self.outcome, "success": self.success, "duration_s": self.duration_s}


def run_trial(spec: TrialSpec, seed: int) -> TrialResult:
    """Run one simulated trial of ``spec`` with ``seed`` (a plain top-level function)."""
    runner = {"serpentine": _serpentine, "pick": _pick, "dynamic": _dynamic}[spec.task]
    return runner(spec, int(seed))


def check_spec(spec: TrialSpec) -> None:
    """Raise a one-line error now for a spec no trial of it can run (before any worker)."""
    if spec.task == "serpentine":
        for sign in (-1.0, 1.0):  # both ends of the placement jitter must fit the rig
            _cylinders(spec, shift=sign * float(spec.get("placement", 0.0)))
    elif spec.task == "pick":
        pick_scene_for(spec)
    else:
        dynamic_plan_for(spec)


# --------------------------------------------------------------------------- serpentine


def _cylinders(spec: TrialSpec, *, shift: float = 0.0) -> tuple[Any, ...]:
    from sim2d.serpentine import ChainGeometry, SerpentineSimError
    from sim2d.serpentine_rig import check_layout
    from sim2d.serpentine_setup import bare_object, grasp_cylinders, palm_x, round_object

    g = spec.get
    geom = ChainGeometry()

    def one(obj: str | None, radius: float | None, mu: float | None, mass: float | None) -> Any:
        if obj is not None:
            return round_object(obj, mu=mu, mass_kg=mass)
        if radius is None:
            return None
        if mu is None:
            raise SerpentineSimError("a cylinder given by radius needs the parameter mu")
        return bare_object(radius, mu=mu, mass_kg=mass)

    if g("object") is not None and g("radius") is not None:
        raise SweepError("give object or radius, not both")
    first = one(g("object"), g("radius"), g("mu"), g("mass"))
    if first is None:
        raise SweepError("serpentine trials need the parameter object or radius")
    mu2 = g("mu2", g("mu"))
    second = one(g("object2"), g("radius2"), mu2 if mu2 is not None else first.mu, g("mass2"))
    x = palm_x(geom, position=g("position"), x_m=g("x")) + shift
    x2 = g("x2")
    specs = grasp_cylinders(
        first,
        second,
        geometry=geom,
        x_m=x,
        x2_m=None if x2 is None else float(x2) + shift,
        mu_table=float(g("mu_table", 0.3)),
    )
    check_layout(specs, geom)
    return specs


def _serpentine(spec: TrialSpec, seed: int) -> TrialResult:
    from sim2d.serpentine import simulate_grasp

    rng = np.random.default_rng(seed)
    placement = float(spec.get("placement", 0.0))
    shift = float(rng.uniform(-placement, placement)) if placement else 0.0
    res = simulate_grasp(
        _cylinders(spec, shift=shift),
        duration_s=float(spec.get("duration", 10.0)),
        torque_noise_nm=float(spec.get("torque_noise", 0.0)),
        force_noise_n=float(spec.get("force_noise", 0.0)),
        disturbance_n=(float(spec.get("push_x", 0.0)), float(spec.get("push_y", 0.0))),
        seed=int(rng.integers(2**32)),
    )
    return TrialResult(res.outcome, res.outcome == "held", res.trajectory.duration_s, res.wall_s)


# --------------------------------------------------------------------------- pick


def pick_row(spec: TrialSpec) -> Any:
    """The object's first Table 4.1 dd-arm pick row (the defaults of a pick spec), or None."""
    from twin.library import load_library

    entry = load_library().object(str(spec.get("object")).partition("@")[0])
    rows = [t for t in entry.trials if t.task == "pick" and t.platform == "dd-arm"]
    return rows[0] if rows else None


def _offset_object(obj: Any, *, mass: Any, com_offset: Any) -> Any:
    from twin.geometry import PlanarObject

    if mass is None and com_offset is None:
        return obj
    m = obj.mass if mass is None else float(mass)
    com = obj.com + np.array([float(com_offset or 0.0), 0.0])
    inertia = obj.inertia_com * m / obj.mass
    return PlanarObject(obj.polygon, mass=m, com=com, inertia_com=inertia, name=obj.name)


#: Plans made by another process for these specs (:func:`seed_plans`), used as they are.
_SEEDED: dict[tuple[str, TrialSpec], Any] = {}


def planned_for(specs: list[TrialSpec]) -> dict[tuple[str, TrialSpec], Any]:
    """This process's plans of the pick and dynamic ``specs`` (computing any not cached)."""
    out: dict[tuple[str, TrialSpec], Any] = {}
    for spec in specs:
        if spec.task == "pick":
            out["pick", spec] = pick_scene_for(spec)
        elif spec.task == "dynamic":
            out["dynamic", spec] = dynamic_plan_for(spec)
    return out


def seed_plans(plans: dict[tuple[str, TrialSpec], Any]) -> None:
    """Take plans made elsewhere (:func:`planned_for`): a worker process's initializer.

    A plan is a pure function of its spec, so a copy is what this process would
    compute (0.75 s for a Table 4.1 pick); trial results do not change.
    """
    _SEEDED.update(plans)


@lru_cache(maxsize=64)
def pick_scene_for(spec: TrialSpec) -> Any:
    """Plan and scene of a pick spec: deterministic, so cached per process."""
    seeded = _SEEDED.get(("pick", spec))
    if seeded is not None:
        return seeded
    from sim2d.tipping_scene import pick_scene
    from twin.library import load_library, planar_object
    from twin.pick_search import find_pick_plan

    lib, row = load_library(), pick_row(spec)
    surface = spec.get("surface", row.surface if row else None)
    ee_name = spec.get("end_effector", row.end_effector if row else None)
    if ee_name is None or (surface is None and spec.get("mu_ground") is None):
        raise SweepError(
            f"{spec.get('object')!r} has no Table 4.1 dd-arm pick row: give end_effector and "
            f"surface (or mu_ground)"
        )
    ee = lib.end_effector(str(ee_name))
    name = str(spec.get("object"))
    if "@" not in name and row is not None and row.variant not in (None, "base"):
        name = f"{name}@{row.variant}"
    obj = _offset_object(
        planar_object(name), mass=spec.get("mass"), com_offset=spec.get("com_offset")
    )
    mu = spec.get("mu", ee.finger_mu)
    mu_ground = spec.get("mu_ground", lib.surface(str(surface)).mu if surface else None)
    plan = find_pick_plan(
        obj,
        delta=float(spec.get("delta", ee.separation_m)),
        mu=float(mu),
        mu_ground=None if mu_ground is None else float(mu_ground),
        lift_height=0.02,
    )
    return pick_scene(plan, pivot_offset_m=float(spec.get("pivot_offset", 0.0)))


def _pick(spec: TrialSpec, seed: int) -> TrialResult:
    from sim2d.arm_plant import TorqueSensing
    from sim2d.tipping import simulate

    sensing = TorqueSensing(
        noise_fraction=float(spec.get("torque_noise", 0.2)),
        bias_fraction=float(spec.get("torque_bias", 0.0)),
        filter_time_s=float(spec.get("torque_filter", 0.01)),
    )
    res = simulate(
        pick_scene_for(spec),
        task="pick",
        seed=seed,
        sensing=sensing,
        max_time_s=float(spec.get("max_time", 40.0)),
    )
    return TrialResult(res.outcome, res.outcome == "held", res.duration_s, res.wall_time_s)


# --------------------------------------------------------------------------- dynamic


def _point(text: Any, name: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in str(text).split(","))
    except ValueError:
        raise SweepError(f"{name} must be 'x,y' in metres, got {text!r}") from None
    return x, y


@lru_cache(maxsize=64)
def dynamic_plan_for(spec: TrialSpec) -> Any:
    """The dynamic plan of a spec: deterministic, so cached per process."""
    seeded = _SEEDED.get(("dynamic", spec))
    if seeded is not None:
        return seeded
    from sim2d.dynamic import plan_for_scale
    from twin.dynamic_mechanics import DynamicGrasp
    from twin.library import planar_object

    obj = _offset_object(
        planar_object(str(spec.get("object"))),
        mass=spec.get("mass"),
        com_offset=spec.get("com_offset"),
    )
    mu_ground = spec.get("mu_ground")
    grasp = DynamicGrasp.on_edges(
        obj,
        _point(spec.get("p1"), "p1"),
        _point(spec.get("p2"), "p2"),
        mu=float(spec.get("mu", 0.4)),
        mu_ground=None if mu_ground is None else float(mu_ground),
    )
    duration = spec.get("duration")
    return plan_for_scale(
        grasp,
        h0_scale=float(spec.get("h0_scale", 1.2)),
        duration=None if duration is None else float(duration),
    )


def _dynamic(spec: TrialSpec, seed: int) -> TrialResult:
    from sim2d.dynamic import DynamicSimConfig, simulate_dynamic_pick

    plan = dynamic_plan_for(spec)
    spread = float(spec.get("mu_spread", 0.0))
    if not 0.0 <= spread < 1.0:
        raise SweepError(f"mu_spread must be in [0, 1), got {spread}")
    u = np.random.default_rng(seed).uniform(-1.0, 1.0, size=2) if spread else np.zeros(2)
    res = simulate_dynamic_pick(
        plan,
        config=DynamicSimConfig(settle_s=float(spec.get("settle", 0.5))),
        mu_p1=plan.grasp.mu * (1 + spread * float(u[0])),
        mu_ground=plan.grasp.mu_ground * (1 + spread * float(u[1])),
    )
    return TrialResult(res.outcome, res.outcome == "held", res.duration_s, res.wall_time_s)


# --------------------------------------------------------------------------- measured


@dataclass(frozen=True)
class Measured:
    """The thesis's counts matching a grid point: summed ``trials``/``successes`` of ``rows``."""

    trials: int
    successes: int
    rows: tuple[dict[str, Any], ...]


def measured_for(spec: TrialSpec) -> Measured | None:
    """Table 4.1 / 5.1 / 6.2 / 6.3 counts of the same object(s), task and setting, or None.

    Serpentine: the Table 6.2 row at ``position`` (B by default; none for an
    ``x``) or the Table 6.3 pair of ``object`` and ``object2``. Pick: the
    object's Table 4.1 dd-arm pick rows on the trial's surface and variant.
    Dynamic: the object's Table 5.1 rows.
    """
    from twin.library import load_library

    name = spec.get("object")
    if name is None:
        return None
    lib = load_library()
    key, _, variant = str(name).partition("@")
    entry = lib.object(key)
    rows: list[dict[str, Any]] = []
    if spec.task == "serpentine":
        from sim2d.serpentine_setup import measured_rows

        second = spec.get("object2")
        if second is not None:
            second = lib.object(str(second).partition("@")[0]).name
        elif spec.get("radius2") is not None:
            return None
        position = None if spec.get("x") is not None else spec.get("position", "B")
        for m in measured_rows(entry.name, second, position=position):
            rows.append(
                {"table": m.table, "position": m.position, "pair": m.pair, "trials": m.trials,
                 "successes": m.successes}
            )  # fmt: skip
    elif spec.task == "pick":
        row = pick_row(spec)
        surface = spec.get("surface", row.surface if row else None)
        want = variant or (row.variant if row else None)
        for t in entry.trials:
            if t.task == "pick" and t.platform == "dd-arm" and t.surface == surface:
                if want is None or t.variant == want:
                    rows.append(
                        {"table": t.table, "surface": t.surface, "variant": t.variant,
                         "trials": t.trials, "successes": t.successes}
                    )  # fmt: skip
    else:
        for t in entry.trials:
            if t.task == "dynamic-pick":
                rows.append(
                    {"table": t.table, "end_effector": t.end_effector, "trials": t.trials,
                     "successes": t.successes}
                )  # fmt: skip
    rows = [r for r in rows if r["successes"] is not None]
    if not rows:
        return None
    return Measured(
        sum(int(r["trials"]) for r in rows), sum(int(r["successes"]) for r in rows), tuple(rows)
    )
