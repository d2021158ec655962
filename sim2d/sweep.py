"""Parameter sweeps over simulated trials: the twin's counterpart of Tables 4.1, 5.1, 6.2, 6.3.

A :class:`SweepSpec` is a task, fixed parameters, a grid of varied parameters
(the Cartesian product, in the order given, the last varying fastest), a
number of trials per grid point and a base seed. Trial ``j`` of point ``i``
gets the seed :func:`trial_seed` ``(seed, i, j)`` — a pure function of the
three numbers — and :func:`sim2d.sweep_trials.run_trial` is a pure function of
(spec, seed), so the sweep gives identical results on any executor:

* in this process (``workers=1``),
* on local processes (a ``concurrent.futures.ProcessPoolExecutor`` with the
  ``forkserver`` start method, safe beside threads), ``workers=N``;
* on a Dask distributed cluster (``dask="tcp://HOST:PORT"``), whose workers
  must run the same environment (``pip install -e .``).

Each point reports successes out of trials, the rate and its 95 % Wilson score
interval (:func:`wilson_interval`), the count of each outcome and, where the
library has them, the thesis's counts for the same object and setting
(:func:`sim2d.sweep_trials.measured_for`). docs/sweep.md describes the format.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import time
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim2d.sweep_trials import (
    TASKS,
    Measured,
    Param,
    SweepError,
    TrialResult,
    TrialSpec,
    check_spec,
    measured_for,
    run_trial,
)

__all__ = [
    "Z95",
    "SweepError",
    "SweepReport",
    "SweepSpec",
    "TrialResult",
    "TrialSpec",
    "default_workers",
    "parse_vary",
    "run_sweep",
    "run_trial",
    "trial_seed",
    "wilson_interval",
]

#: Standard normal quantile of 0.975: the two-sided 95 % interval.
Z95 = 1.959963984540054
#: Most grid points × trials a sweep may ask for.
MAX_TRIALS = 1_000_000
#: ``progress(done, total)`` is called after every finished trial.
Progress = Callable[[int, int], None]


def wilson_interval(successes: int, trials: int, *, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval (lo, hi) of a binomial proportion (Wilson 1927).

    The set of p with |p̂ − p| ≤ z·sqrt(p(1 − p)/n), p̂ = successes/trials:
    centre (p̂ + z²/2n)/(1 + z²/n), half-width z/(1 + z²/n)·sqrt(p̂(1 − p̂)/n + z²/4n²).
    Unlike p̂ ± z·sqrt(p̂(1 − p̂)/n) it stays in [0, 1] and is not empty at 0/n or
    n/n. ``trials = 0`` gives (0, 1).
    """
    if isinstance(successes, bool) or isinstance(trials, bool):
        raise SweepError("successes and trials must be integers")
    n, k = int(trials), int(successes)
    if n != trials or k != successes or n < 0 or not 0 <= k <= n:
        raise SweepError(f"need integers 0 <= successes <= trials, got {successes}/{trials}")
    if not (math.isfinite(z) and z > 0):
        raise SweepError(f"z must be a finite number > 0, got {z}")
    if n == 0:
        return 0.0, 1.0
    p = k / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    # exact at the ends: the interval of 0/n starts at 0, that of n/n ends at 1
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return lo, hi


def trial_seed(seed: int, point: int, trial: int) -> int:
    """Seed (0 … 2³² − 1) of trial ``trial`` of grid point ``point`` in a sweep seeded ``seed``.

    ``numpy.random.SeedSequence(seed, spawn_key=(point, trial))``: independent
    streams, the same in every process and on every machine.
    """
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(point), int(trial)))
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def _scalar(text: str) -> Param:
    try:
        v = float(text)
    except ValueError:
        return text
    return int(v) if v.is_integer() and "." not in text and "e" not in text.lower() else v


def parse_vary(text: str) -> tuple[str, tuple[Param, ...]]:
    """``NAME=START:STOP:NUM`` (NUM values evenly spaced, ends included), ``NAME=A,B,C``
    (a list of numbers or names) or ``NAME=V`` → (name, values)."""
    name, sep, rhs = text.partition("=")
    name = name.strip()
    if not sep or not name or not rhs.strip():
        raise SweepError(f"--vary must be NAME=START:STOP:NUM or NAME=A,B,..., got {text!r}")
    if ":" in rhs:
        parts = rhs.split(":")
        try:
            if len(parts) != 3:
                raise ValueError
            start, stop, num = float(parts[0]), float(parts[1]), int(parts[2])
        except ValueError:
            raise SweepError(
                f"--vary {name}: a range is START:STOP:NUM (numbers, NUM an integer), got {rhs!r}"
            ) from None
        if num < 1 or not (math.isfinite(start) and math.isfinite(stop)):
            raise SweepError(f"--vary {name}: need finite ends and NUM >= 1, got {rhs!r}")
        values: tuple[Param, ...] = tuple(float(v) for v in np.linspace(start, stop, num))
    else:
        values = tuple(_scalar(v.strip()) for v in rhs.split(",") if v.strip())
    if not values:
        raise SweepError(f"--vary {name}: no values in {rhs!r}")
    return name, values


@dataclass(frozen=True)
class SweepSpec:
    """What to sweep: ``task``, fixed ``base`` parameters, the ``vary`` grid (name,
    values) in order, ``trials`` per grid point and the base ``seed``."""

    task: str
    base: tuple[tuple[str, Param], ...] = ()
    vary: tuple[tuple[str, tuple[Param, ...]], ...] = ()
    trials: int = 10
    seed: int = 0

    def __post_init__(self) -> None:
        if self.task not in TASKS:
            raise SweepError(f"task must be one of {', '.join(TASKS)}, got {self.task!r}")
        if isinstance(self.trials, bool) or not isinstance(self.trials, int) or self.trials < 1:
            raise SweepError(f"trials must be an integer >= 1, got {self.trials!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise SweepError(f"seed must be an integer >= 0, got {self.seed!r}")
        names = [n for n, _ in self.vary]
        if len(set(names)) != len(names):
            raise SweepError(f"a parameter is varied twice: {names}")
        both = set(names) & {n for n, _ in self.base}
        if both:
            raise SweepError(f"parameters both fixed and varied: {sorted(both)}")
        for n, values in self.vary:
            if not values:
                raise SweepError(f"--vary {n}: no values")
        if len(self.points()) * self.trials > MAX_TRIALS:
            raise SweepError(f"a sweep runs at most {MAX_TRIALS} trials")

    def points(self) -> list[dict[str, Param]]:
        """Parameters of every grid point (base plus one combination of the varied values)."""
        names = [n for n, _ in self.vary]
        grid = itertools.product(*(v for _, v in self.vary))
        return [dict(self.base) | dict(zip(names, combo, strict=True)) for combo in grid]

    def trial_specs(self) -> list[TrialSpec]:
        """One validated :class:`TrialSpec` per grid point."""
        return [TrialSpec.make(self.task, p) for p in self.points()]

    def to_dict(self) -> dict[str, Any]:
        """The JSON sweep-file form (see :meth:`from_dict`)."""
        return {
            "task": self.task,
            "base": dict(self.base),
            "vary": {n: list(v) for n, v in self.vary},
            "trials": self.trials,
            "seed": self.seed,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SweepSpec:
        """From ``{"task", "base": {name: value}, "vary": {name: [values] | "START:STOP:NUM"},
        "trials", "seed"}`` (``base``, ``vary``, ``trials``, ``seed`` optional)."""
        if not isinstance(data, Mapping):
            raise SweepError(f"a sweep spec is a JSON object, got {type(data).__name__}")
        extra = set(data) - {"task", "base", "vary", "trials", "seed"}
        if extra:
            raise SweepError(f"unknown sweep-spec field(s) {', '.join(sorted(extra))}")
        base = data.get("base", {})
        vary = data.get("vary", {})
        if not isinstance(base, Mapping) or not isinstance(vary, Mapping):
            raise SweepError("sweep-spec fields base and vary must be JSON objects")
        grid: list[tuple[str, tuple[Param, ...]]] = []
        for name, values in vary.items():
            if isinstance(values, str):
                grid.append(parse_vary(f"{name}={values}"))
            elif isinstance(values, list) and values:
                grid.append((str(name), tuple(values)))
            else:
                raise SweepError(f"vary {name}: a list of values or 'START:STOP:NUM'")
        return cls(
            task=str(data.get("task")),
            base=tuple(sorted(base.items())),
            vary=tuple(grid),
            trials=data.get("trials", 10),
            seed=data.get("seed", 0),
        )

    @classmethod
    def load(cls, path: str) -> SweepSpec:
        """Read a JSON sweep file."""
        with open(path, encoding="utf-8") as f:
            try:
                data = json.load(f)
            except json.JSONDecodeError as exc:
                raise SweepError(f"{path}: not valid JSON ({exc})") from None
        return cls.from_dict(data)


@dataclass(frozen=True)
class PointResult:
    """One grid point: its parameters, per-trial seeds and results, the thesis's counts."""

    params: dict[str, Param]
    seeds: tuple[int, ...]
    results: tuple[TrialResult, ...]
    measured: Measured | None

    @property
    def successes(self) -> int:
        return sum(r.success for r in self.results)

    def to_dict(self, *, per_trial: bool = False) -> dict[str, Any]:
        """``{params, trials, successes, rate, ci95, outcomes, mean_duration_s, measured}``."""
        n, k = len(self.results), self.successes
        out: dict[str, Any] = {
            "params": self.params,
            "trials": n,
            "successes": k,
            "rate": k / n,
            "ci95": list(wilson_interval(k, n)),
            "outcomes": dict(sorted(Counter(r.outcome for r in self.results).items())),
            "mean_duration_s": float(np.mean([r.duration_s for r in self.results])),
            "measured": None,
        }
        m = self.measured
        if m is not None:
            out["measured"] = {
                "trials": m.trials,
                "successes": m.successes,
                "rate": m.successes / m.trials,
                "ci95": list(wilson_interval(m.successes, m.trials)),
                "rows": list(m.rows),
            }
        if per_trial:
            out["per_trial"] = [
                {"seed": s, **r.to_dict()} for s, r in zip(self.seeds, self.results, strict=True)
            ]
        return out


@dataclass(frozen=True)
class SweepReport:
    """A finished sweep: the spec, per-point results, how it ran and how long it took."""

    spec: SweepSpec
    points: tuple[PointResult, ...]
    backend: str
    workers: int
    wall_s: float

    @property
    def total_trials(self) -> int:
        return sum(len(p.results) for p in self.points)

    def to_dict(self, *, per_trial: bool = False) -> dict[str, Any]:
        """The ``twin sweep --json`` object (docs/sweep.md)."""
        n = self.total_trials
        k = sum(p.successes for p in self.points)
        sim_s = sum(r.duration_s for p in self.points for r in p.results)
        return {
            "task": self.spec.task,
            "spec": self.spec.to_dict(),
            "points": [p.to_dict(per_trial=per_trial) for p in self.points],
            "total_trials": n,
            "successes": k,
            "rate": k / n,
            "ci95": list(wilson_interval(k, n)),
            "backend": self.backend,
            "workers": self.workers,
            "wall_s": self.wall_s,
            "trials_per_s": n / self.wall_s if self.wall_s > 0 else None,
            "simulated_s": sim_s,
        }


def default_workers() -> int:
    """Cores this process may use (all of them, by default)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def _run_local(
    jobs: Sequence[tuple[TrialSpec, int]], workers: int, progress: Progress | None
) -> list[TrialResult]:
    total = len(jobs)
    if workers == 1:
        out: list[TrialResult] = []
        for spec, seed in jobs:
            out.append(run_trial(spec, seed))
            if progress:
                progress(len(out), total)
        return out
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from sim2d.sweep_trials import planned_for, seed_plans

    ctx = multiprocessing.get_context("forkserver")
    # the workers start with the plans this process made when it checked the specs
    # (each worker would spend ~0.75 s per Table 4.1 pick plan); preloading more than
    # sim2d.sweep in the fork server only moves the twin's imports (~0.7 s) from the
    # workers, which import in parallel, to the server, which imports before any
    # worker starts
    ctx.set_forkserver_preload(["sim2d.sweep"])
    plans = planned_for(list(dict.fromkeys(spec for spec, _ in jobs)))
    results: list[TrialResult | None] = [None] * total
    with ProcessPoolExecutor(
        max_workers=workers, mp_context=ctx, initializer=seed_plans, initargs=(plans,)
    ) as pool:
        futures = {pool.submit(run_trial, spec, seed): i for i, (spec, seed) in enumerate(jobs)}
        for done, fut in enumerate(as_completed(futures), start=1):
            results[futures[fut]] = fut.result()
            if progress:
                progress(done, total)
    return [r for r in results if r is not None]


def _run_dask(
    jobs: Sequence[tuple[TrialSpec, int]], address: str, progress: Progress | None
) -> tuple[list[TrialResult], int]:
    from distributed import Client, as_completed

    total = len(jobs)
    try:
        client = Client(address, timeout="20s")
    except OSError as exc:
        raise SweepError(f"cannot reach the Dask scheduler at {address!r}: {exc}") from None
    with client:
        n_workers = len(client.nthreads())
        futures = client.map(
            run_trial, [s for s, _ in jobs], [seed for _, seed in jobs], pure=False
        )
        index = {f.key: i for i, f in enumerate(futures)}
        results: list[TrialResult | None] = [None] * total
        for done, fut in enumerate(as_completed(futures), start=1):
            results[index[fut.key]] = fut.result()
            if progress:
                progress(done, total)
    return [r for r in results if r is not None], n_workers


def run_sweep(
    spec: SweepSpec,
    *,
    workers: int | None = None,
    dask: str | None = None,
    progress: Progress | None = None,
) -> SweepReport:
    """Run every trial of ``spec`` (module docstring) and aggregate per grid point.

    ``workers``: local processes (default all cores; 1 runs in this process);
    ``dask``: a scheduler address instead. Bad specs raise :class:`SweepError`
    (or the twin's own input error) before any trial runs.
    """
    if dask is not None and workers is not None:
        raise SweepError("give --workers or --dask, not both")
    n_workers = default_workers() if workers is None else workers
    if isinstance(n_workers, bool) or not isinstance(n_workers, int) or n_workers < 1:
        raise SweepError(f"workers must be an integer >= 1, got {workers!r}")
    point_specs = spec.trial_specs()
    for ts in point_specs:
        try:
            check_spec(ts)
        except ValueError as exc:  # every TwinInputError: say which grid point
            where = ", ".join(f"{k}={v}" for k, v in ts.params) or "(no parameters)"
            raise SweepError(f"grid point {where}: {exc}") from exc
    seeds = [
        [trial_seed(spec.seed, i, j) for j in range(spec.trials)] for i in range(len(point_specs))
    ]
    jobs = [(ts, s) for ts, row in zip(point_specs, seeds, strict=True) for s in row]
    if progress:
        progress(0, len(jobs))
    t0 = time.perf_counter()
    if dask is not None:
        results, n_workers = _run_dask(jobs, dask, progress)
        backend = "dask"
    else:
        n_workers = min(n_workers, len(jobs))
        results = _run_local(jobs, n_workers, progress)
        backend = "in-process" if n_workers == 1 else "processes"
    wall = time.perf_counter() - t0
    points = []
    for i, (ts, row) in enumerate(zip(point_specs, seeds, strict=True)):
        chunk = tuple(results[i * spec.trials : (i + 1) * spec.trials])
        points.append(PointResult(dict(ts.params), tuple(row), chunk, measured_for(ts)))
    return SweepReport(spec, tuple(points), backend, n_workers, wall)
