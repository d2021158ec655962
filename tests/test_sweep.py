"""``twin sweep`` and sim2d.sweep: Wilson intervals, seeds, grid specs, identical results
in this process, on local processes and on a Dask ``LocalCluster``, thesis counts, CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim2d.sweep import (
    Z95,
    SweepError,
    SweepSpec,
    TrialSpec,
    parse_vary,
    run_sweep,
    run_trial,
    trial_seed,
    wilson_interval,
)
from sim2d.sweep_trials import measured_for

# --------------------------------------------------------------------------- Wilson


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    [  # Newcombe (1998), Stat. Med. 17:857, Table I, method 3 (Wilson score)
        (81, 263, 0.2553, 0.3662),
        (15, 148, 0.0624, 0.1605),
        (0, 20, 0.0, 0.1611),
        (1, 29, 0.0061, 0.1718),
        (29, 29, 0.8830, 1.0),
    ],
)
def test_wilson_interval_matches_published_values(k: int, n: int, lo: float, hi: float) -> None:
    assert wilson_interval(k, n) == pytest.approx((lo, hi), abs=5e-5)


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 400).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_ends_solve_the_score_equation(kn: tuple[int, int]) -> None:
    """Each open end p solves (p̂ − p)² = z² p (1 − p) / n; the interval holds p̂ and
    mirrors under k → n − k."""
    k, n = kn
    lo, hi = wilson_interval(k, n)
    p_hat = k / n
    assert 0.0 <= lo <= p_hat <= hi <= 1.0
    for p, is_end in ((lo, k > 0), (hi, k < n)):
        if is_end:
            assert (p_hat - p) ** 2 == pytest.approx(Z95**2 * p * (1 - p) / n, rel=1e-9)
    lo2, hi2 = wilson_interval(n - k, n)
    assert (lo2, hi2) == pytest.approx((1 - hi, 1 - lo), abs=1e-12)


def test_wilson_input_errors() -> None:
    assert wilson_interval(0, 0) == (0.0, 1.0)
    with pytest.raises(SweepError, match=r"need integers 0 <= successes <= trials, got 6/5"):
        wilson_interval(6, 5)
    with pytest.raises(SweepError, match="z must be a finite number > 0"):
        wilson_interval(1, 5, z=math.nan)


# --------------------------------------------------------------------------- specs and seeds


def test_trial_seeds_are_fixed_and_distinct() -> None:
    seeds = {trial_seed(3, i, j) for i in range(20) for j in range(50)}
    assert len(seeds) == 1000  # independent streams per (point, trial)
    assert trial_seed(3, 4, 5) == trial_seed(3, 4, 5) != trial_seed(4, 4, 5)
    assert all(0 <= s < 2**32 for s in seeds)


def test_vary_syntax() -> None:
    assert parse_vary("mu=0.3:0.6:4") == ("mu", pytest.approx((0.3, 0.4, 0.5, 0.6)))
    assert parse_vary("position=A,B,C") == ("position", ("A", "B", "C"))
    assert parse_vary("torque_noise=0.02") == ("torque_noise", (0.02,))
    with pytest.raises(SweepError, match="a range is START:STOP:NUM"):
        parse_vary("mu=0.3:0.6")
    with pytest.raises(SweepError, match="--vary must be NAME=START:STOP:NUM"):
        parse_vary("mu")


def test_grid_order_and_file_round_trip(tmp_path: Path) -> None:
    spec = SweepSpec(
        "serpentine",
        base=(("object", "t62-02-metal-spool"),),
        vary=(("position", ("B", "C")), ("mu", (0.3, 0.4))),
        trials=2,
        seed=5,
    )
    assert [(p["position"], p["mu"]) for p in spec.points()] == [
        ("B", 0.3), ("B", 0.4), ("C", 0.3), ("C", 0.4)
    ]  # fmt: skip
    path = tmp_path / "sweep.json"
    path.write_text(json.dumps(spec.to_dict()))
    assert SweepSpec.load(str(path)) == spec
    text = {"task": "serpentine", "vary": {"mu": "0.3:0.4:2"}, "base": {"object": "x"}}
    assert SweepSpec.from_dict(text).vary == (("mu", (0.3, 0.4)),)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: SweepSpec("grasp"), "task must be one of serpentine, pick, dynamic"),
        (lambda: SweepSpec("pick", trials=0), "trials must be an integer >= 1"),
        (lambda: SweepSpec("pick", base=(("mu", 0.3),), vary=(("mu", (0.2,)),)), "both fixed"),
        (lambda: TrialSpec.make("serpentine", {"com_offset": 0.01}), "take no parameter"),
        (lambda: TrialSpec.make("serpentine", {"mu": "high"}), "mu must be a number"),
        (lambda: TrialSpec.make("dynamic", {"object": "t51-03"}), "need the parameter 'p1'"),
        (lambda: SweepSpec.from_dict({"task": "pick", "grid": {}}), "unknown sweep-spec field"),
    ],
)
def test_spec_errors(make: Any, message: str) -> None:
    with pytest.raises(SweepError, match=message):
        make()


# --------------------------------------------------------------------------- executors

#: Noise and placement jitter make the trials of one point differ; 2 points × 2 trials.
NOISY = SweepSpec(
    "serpentine",
    base=(("object", "t62-02-metal-spool"), ("placement", 0.01), ("torque_noise", 0.03)),
    vary=(("mu", (0.3, 0.4)),),
    trials=2,
    seed=11,
)


@pytest.fixture(scope="module")
def in_process() -> Any:
    return run_sweep(NOISY, workers=1)


def test_each_trial_is_a_pure_function_of_spec_and_seed(in_process: Any) -> None:
    point = in_process.points[1]
    assert point.params == {"mu": 0.4, "object": "t62-02-metal-spool", "placement": 0.01,
                            "torque_noise": 0.03}  # fmt: skip
    spec = TrialSpec.make("serpentine", point.params)
    assert point.seeds == (trial_seed(11, 1, 0), trial_seed(11, 1, 1))
    assert run_trial(spec, point.seeds[1]) == point.results[1]
    # the seed drives the jitter and the noise: the two trials differ
    durations = {r.duration_s for p in in_process.points for r in p.results}
    assert len(durations) == 4


def test_local_processes_give_identical_results(in_process: Any) -> None:
    report = run_sweep(NOISY, workers=2)
    assert report.backend == "processes" and report.workers == 2
    assert report.points == in_process.points


def test_a_dask_cluster_gives_identical_results(in_process: Any) -> None:
    from distributed import LocalCluster

    with LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0"
    ) as cluster:
        report = run_sweep(NOISY, dask=cluster.scheduler_address)
    assert report.backend == "dask" and report.workers == 2
    assert report.points == in_process.points
    data = report.to_dict(per_trial=True)
    expect = in_process.to_dict(per_trial=True)
    assert data["points"] == expect["points"] and data["total_trials"] == 4
    with pytest.raises(SweepError, match="give --workers or --dask, not both"):
        run_sweep(NOISY, workers=2, dask=cluster.scheduler_address)


def test_a_bad_grid_point_fails_before_any_trial() -> None:
    spec = SweepSpec("serpentine", base=(("object", "t62-01-coffee-package"),),
                     vary=(("x", (0.11, -0.01)),), trials=1)  # fmt: skip
    message = r"grid point object=t62-01-coffee-package, x=-0.01: cylinder 'object' .* overlaps"
    with pytest.raises(SweepError, match=message):
        run_sweep(spec, workers=1)


def test_every_palm_position_runs_beside_its_table_6_2_row() -> None:
    """Issue 4: positions A and C run in a sweep (they were refused at A), each point
    beside the thesis's own row for that position."""
    spec = SweepSpec("serpentine", base=(("object", "t62-07-oil-canister"),),
                     vary=(("position", ("A", "B", "C")),), trials=1)  # fmt: skip
    report = run_sweep(spec, workers=1)
    points = [p.to_dict() for p in report.points]
    assert [(p["params"]["position"], p["measured"]["trials"], p["measured"]["successes"])
            for p in points] == [("A", 5, 5), ("B", 5, 5), ("C", 5, 4)]  # fmt: skip
    assert [p["outcomes"] for p in points] == [{"held": 1}] * 3  # n_f = 1: one link is enough


# --------------------------------------------------------------------------- other twins


def test_dynamic_trials_run_and_read_table_5_1() -> None:
    spec = TrialSpec.make(
        "dynamic",
        {"object": "t51-03-aluminum-8020", "p1": "-0.0127,0.25", "p2": "0.0127,0.30",
         "duration": 0.7, "settle": 0.3, "h0_scale": 1.2},
    )  # fmt: skip
    result = run_trial(spec, 1)
    assert result.outcome == "held" and result.success
    assert result.duration_s == pytest.approx(1.0 + 0.7 + 0.1 + 0.3, abs=0.2)
    m = measured_for(spec)
    assert m is not None and (m.trials, m.successes) == (30, 30)  # Table 5.1 #3


def test_pick_rows_follow_the_surface() -> None:
    rubber = measured_for(TrialSpec.make("pick", {"object": "t41-07-beverage-container"}))
    carpet = measured_for(
        TrialSpec.make("pick", {"object": "t41-07-beverage-container", "surface": "carpet"})
    )
    assert rubber is not None and (rubber.trials, rubber.successes) == (30, 27)
    assert carpet is not None and (carpet.trials, carpet.successes) == (50, 41)


def test_a_pick_trial_runs_in_the_tipping_twin() -> None:
    pytest.importorskip("sim2d.tipping")
    spec = TrialSpec.make("pick", {"object": "t41-07-beverage-container", "torque_noise": 0.0})
    result = run_trial(spec, 0)
    assert result.outcome in ("held", "slipped", "dropped")
    assert result.success == (result.outcome == "held") and result.duration_s > 0


# --------------------------------------------------------------------------- CLI

CLI = ("sweep", "serpentine", "--object", "t62-02-metal-spool", "--vary", "position=B,C")


def test_cli_json_per_point_with_thesis_counts(cli: Any) -> None:
    code, data, err = cli(*CLI, "--trials", "2", "--workers", "1", "--json")
    assert code == 0, err
    assert data["task"] == "serpentine" and data["total_trials"] == 4
    b, c = data["points"]
    assert b["params"] == {"object": "t62-02-metal-spool", "position": "B"}
    assert set(b) >= {"params", "trials", "successes", "rate", "ci95", "outcomes", "measured"}
    assert b["rate"] == b["successes"] / b["trials"]
    assert b["ci95"] == pytest.approx(list(wilson_interval(b["successes"], b["trials"])))
    # the thesis's Table 6.2 counts beside the simulated ones, per position
    assert b["measured"]["rows"] == [{"table": "6.2", "position": "B", "pair": None,
                                      "trials": 5, "successes": 5}]  # fmt: skip
    assert (c["measured"]["trials"], c["measured"]["successes"]) == (5, 5)


def test_cli_spec_file_gives_the_same_sweep(cli: Any, tmp_path: Path) -> None:
    spec = {"task": "serpentine", "base": {"object": "t62-02-metal-spool"},
            "vary": {"position": ["B", "C"]}, "trials": 2, "seed": 0}  # fmt: skip
    path = tmp_path / "s.json"
    path.write_text(json.dumps(spec))
    code, from_file, err = cli("sweep", "--spec", str(path), "--workers", "1", "--json")
    assert code == 0, err
    code, from_args, err = cli(*CLI, "--trials", "2", "--workers", "1", "--json")
    assert code == 0, err
    assert from_file["points"] == from_args["points"]
    code, out, err = cli("sweep", "--spec", str(path), "--workers", "1", "--no-progress")
    assert code == 0, err
    assert "  position=B: " in out and "thesis 5/5 = 100%" in out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("sweep", "serpentine", "--vary", "mu=0.3:0.6"), "a range is START:STOP:NUM"),
        (("sweep", "serpentine", "--object", "t62-02-metal-spool", "--set", "mass"), "NAME=VALUE"),
        (("sweep", "pick", "--object", "t41-07", "--set", "radius=0.1"), "take no parameter"),
        (("sweep", "serpentine"), "need the parameter object or radius"),
        (("sweep", "serpentine", "--object", "t62-02", "--workers", "0"), "workers must be"),
        (("sweep", "--spec", "nowhere.json", "--trials", "3"), "drop --trials"),
        (("sweep",), "give the task"),
    ],
)
def test_cli_errors_are_one_line_exit_2(cli: Any, args: tuple[str, ...], message: str) -> None:
    code, _, err = cli(*args, "--json")
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1


def test_workers_start_with_the_parents_plans() -> None:
    from sim2d import sweep_trials

    pick = TrialSpec.make("pick", {"object": "t41-07-beverage-container", "max_time": 12.5})
    serp = TrialSpec.make("serpentine", {"radius": 0.03})
    plans = sweep_trials.planned_for([pick, serp])
    assert list(plans) == [("pick", pick)]  # the serpentine has no plan to hand over
    # a worker given a plan uses it as it is, without planning again
    other = TrialSpec.make("pick", {"object": "t41-07-beverage-container", "max_time": 12.25})
    sentinel = object()
    sweep_trials.seed_plans({("pick", other): sentinel})
    try:
        assert sweep_trials.pick_scene_for(other) is sentinel
    finally:
        sweep_trials._SEEDED.clear()
        sweep_trials.pick_scene_for.cache_clear()
