"""Adaptive sweeps: the design, the stopping rule, resume and worker-count independence."""

import json

import numpy as np
import pandas as pd
import pytest

from clogkit import tables
from clogkit.analysis.sigmoid import fit_sigmoid_mle, sigmoid
from clogkit.errors import FitError, ParameterError
from clogkit.sim.adaptive import (
    AdaptiveSpec,
    ReplayRunner,
    counts_at,
    half_width,
    place_runs,
    plan_batch,
    run_adaptive,
    run_information,
)
from clogkit.sim.sweep import SweepSpec, run_seed, run_sweep

TRUE_A, TRUE_B = 1.0, 0.05
GRID = tuple(np.round(np.arange(0.7, 1.3001, 0.025), 10))


def synthetic_run(task):
    """A trial row whose outcome is Bernoulli(P(w/d; a=1.0, b=0.05)), seeded by the task."""
    rng = np.random.default_rng(task.seed)
    clogged = bool(rng.random() < sigmoid(task.w_over_d, TRUE_A, TRUE_B))
    g_over_f0 = task.g / task.f0
    return {
        "trial": task.trial,
        "source": "synthetic",
        "kind": "simulation",
        "material": "bubble-model",
        "outcome": "clogged" if clogged else "drained",
        "n_initial": task.n,
        "n_remaining": 3 if clogged else 0,
        "clogged": clogged,
        "arch_size": 1 if clogged else 0,
        "t_end": 1.0,
        "d": 2.0,
        "d_std": 0.2,
        "w": 2.0 * task.w_over_d,
        "w_over_d": task.w_over_d,
        "hopper_angle_deg": 34.0,
        "length_unit": "R",
        "g_over_f0": g_over_f0,
        "f0": task.f0,
        "seed": task.seed,
        "run": task.run,
    }


class FailOnce:
    """synthetic_run, except that one chosen run raises (a crash in the middle of a batch)."""

    def __init__(self, bad_call):
        self.bad_call, self.calls = bad_call, 0

    def __call__(self, task):
        self.calls += 1
        if self.calls == self.bad_call:
            raise RuntimeError("killed")
        return synthetic_run(task)


def spec(**kw):
    return AdaptiveSpec(**{"g": 0.1, "grid": GRID, "start": 0.8, "batch": 4, "n": 50, **kw})


def test_one_run_information_and_the_centre_rule():
    info = run_information(np.array([1.0, 1.1]), 1.0, 0.05)
    assert info[0, 0, 0] == pytest.approx(0.25 / 0.05**2)  # P(1-P)/b² at the centre
    assert info[0, 1, 1] == 0.0 and info[1, 0, 1] == pytest.approx(info[1, 0, 0] * 2.0)
    # No data yet beyond a symmetric pair: the centre is the best single place.
    grid = np.array(GRID)
    n = np.zeros(grid.size)
    n[[np.argmin(abs(grid - 0.9)), np.argmin(abs(grid - 1.1))]] = 10
    assert place_runs(grid, n, 1.0, 0.05, 1) == [pytest.approx(1.0)]
    # Runs piled at one flank make the other flank worth more than the centre for a.
    n = np.zeros(grid.size)
    n[np.argmin(abs(grid - 1.05))] = 40
    first = place_runs(grid, n, 1.0, 0.05, 1)[0]
    assert first < 1.0


def test_bracketing_then_stopping_rule(tmp_path):
    s = spec()
    report = run_adaptive(
        s, tmp_path, target_ci=0.03, max_runs=400, runner=synthetic_run, workers=1
    )
    assert report.ok and report.half_width <= 0.03
    rows = tables.read_table(tmp_path / "trials.csv", "trials")
    assert report.runs == len(rows) == 4 * report.batches
    # Every batch is on the grid and the run indices count up per w/d from 0.
    for w, sub in rows.groupby("w_over_d"):
        assert np.isclose(GRID, w).any()
        assert sorted(sub["run"]) == list(range(len(sub)))
        assert (sub["seed"] == [run_seed(0, 0.1, 1.0, w, r) for r in sub["run"]]).all()
    # The stop is the first complete batch whose centre interval meets the target.
    record = json.loads((tmp_path / "adaptive.json").read_text())
    keys = [[(round(w, 10), r) for w, r in batch] for batch in record["batches"]]
    rows_key = rows.assign(_k=list(zip(rows["w_over_d"].round(10), rows["run"])))
    widths = []
    for m in range(1, len(keys) + 1):
        taken = {k for batch in keys[:m] for k in batch}
        sub = rows_key[rows_key["_k"].isin(taken)]
        n, k = counts_at(sub, GRID)
        keep = n > 0
        try:
            fit = fit_sigmoid_mle(np.array(GRID)[keep], n[keep], k[keep])
        except FitError:
            fit = None
        widths.append(half_width(fit))
    assert widths[-1] <= 0.03 and all(w > 0.03 for w in widths[:-1])
    n, k = counts_at(rows, GRID)
    keep = n > 0
    assert report.a == pytest.approx(fit_sigmoid_mle(np.array(GRID)[keep], n[keep], k[keep]).a)
    # The first batch went to the prior centre, and the truth is inside the interval.
    assert all(w == pytest.approx(0.8) for w, _ in record["batches"][0])
    assert report.a_lo < TRUE_A < report.a_hi
    # A smaller target continues the same sweep; a larger one has nothing to do.
    again = run_adaptive(
        s, tmp_path, target_ci=0.05, max_runs=400, runner=synthetic_run, workers=1
    )
    assert again.completed == 0


def test_budget_stop_and_refused_changes(tmp_path):
    report = run_adaptive(
        spec(), tmp_path, target_ci=0.001, max_runs=10, runner=synthetic_run, workers=1
    )
    assert report.runs == 8 and "run budget" in report.stopped
    with pytest.raises(ParameterError, match="batch: 4 there, 5 now"):
        run_adaptive(
            spec(batch=5), tmp_path, target_ci=0.1, max_runs=10, runner=synthetic_run, workers=1
        )
    with pytest.raises(ParameterError, match="outside the w/d grid"):
        spec(start=2.0)
    fixed = tmp_path / "fixed"
    fixed.mkdir()
    (fixed / "trials.csv").write_text("w_over_d,outcome\n1.0,clogged\n")
    with pytest.raises(ParameterError, match="not an adaptive sweep folder"):
        run_adaptive(spec(), fixed, target_ci=0.1, max_runs=10, runner=synthetic_run, workers=1)


def test_grid_that_cannot_bracket_the_centre_is_an_error(tmp_path):
    low = AdaptiveSpec(g=0.1, grid=(0.5, 0.55, 0.6), start=0.5, batch=2, n=50)
    with pytest.raises(FitError, match=r"extend the grid \(w_over_d=START:STOP:STEP\)"):
        run_adaptive(low, tmp_path, target_ci=0.05, max_runs=100, runner=synthetic_run, workers=1)


def test_interrupted_and_resumed_equals_uninterrupted(tmp_path):
    s = spec()
    whole = run_adaptive(
        s, tmp_path / "whole", target_ci=0.04, max_runs=200, runner=synthetic_run, workers=1
    )
    # Stopped by its budget after two batches, then resumed.
    run_adaptive(
        s, tmp_path / "parts", target_ci=0.04, max_runs=8, runner=synthetic_run, workers=1
    )
    # A crash in the middle of the next batch: the batch stays recorded as pending.
    crashed = run_adaptive(
        s,
        tmp_path / "parts",
        target_ci=0.04,
        max_runs=200,
        runner=FailOnce(bad_call=10),
        workers=1,
    )
    assert crashed.failed and "rerun" in crashed.stopped
    resumed = run_adaptive(
        s, tmp_path / "parts", target_ci=0.04, max_runs=200, runner=synthetic_run, workers=1
    )
    assert resumed.ok and resumed.runs == whole.runs
    a = pd.read_csv(tmp_path / "whole" / "trials.csv")
    b = pd.read_csv(tmp_path / "parts" / "trials.csv")
    pd.testing.assert_frame_equal(a, b)
    batches = [
        json.loads((tmp_path / d / "adaptive.json").read_text())["batches"]
        for d in ("whole", "parts")
    ]
    assert batches[0] == batches[1]


@pytest.mark.slow
def test_two_workers_give_the_same_files(tmp_path):
    s = spec(batch=6)
    one = run_adaptive(
        s, tmp_path / "one", target_ci=0.05, max_runs=60, runner=synthetic_run, workers=1
    )
    two = run_adaptive(
        s, tmp_path / "two", target_ci=0.05, max_runs=60, runner=synthetic_run, workers=2
    )
    assert one.runs == two.runs
    assert (tmp_path / "one" / "trials.csv").read_text() == (
        tmp_path / "two" / "trials.csv"
    ).read_text()
    batches = [
        json.loads((tmp_path / d / "adaptive.json").read_text())["batches"] for d in ("one", "two")
    ]
    assert batches[0] == batches[1]


def test_adaptive_runs_are_the_fixed_sweeps_runs(tmp_path):
    """With the simulator itself (tiny N): a batch run is the fixed sweep's run, row for row."""
    widths = (0.5, 1.5, 3.0)
    fixed = SweepSpec(g=(0.1,), w_over_d=widths, runs=2, n=40, seed=3)
    run_sweep(fixed, tmp_path / "fixed", workers=1, progress=False)
    rows = tables.read_table(tmp_path / "fixed" / "trials.csv", "trials")
    s = AdaptiveSpec(g=0.1, grid=widths, start=1.5, batch=2, n=40, seed=3)
    run_adaptive(s, tmp_path / "adaptive", target_ci=1e-6, max_runs=2, workers=1)
    mine = tables.read_table(tmp_path / "adaptive" / "trials.csv", "trials")
    assert list(zip(mine["w_over_d"], mine["run"])) == [(1.5, 0), (1.5, 1)]
    theirs = rows[rows["w_over_d"] == 1.5].reset_index(drop=True)
    pd.testing.assert_frame_equal(mine, theirs)
    # Replaying the fixed sweep's table gives the same rows without simulating.
    run_adaptive(
        s,
        tmp_path / "replay",
        target_ci=1e-6,
        max_runs=2,
        runner=ReplayRunner(rows),
        workers=1,
    )
    pd.testing.assert_frame_equal(
        tables.read_table(tmp_path / "replay" / "trials.csv", "trials"), mine
    )


def test_plan_batch_continues_run_indices():
    s = spec()
    rows = pd.DataFrame([synthetic_run(s.task(0.8, r)) for r in range(4)])
    batch = plan_batch(rows, s)
    assert len(batch) == 4
    at_08 = [r for w, r in batch if w == pytest.approx(0.8)]
    assert at_08 == list(range(4, 4 + len(at_08)))


def test_sweep_command_adaptive(tmp_path, capsys):
    from clogkit.cli.main import main

    args = ["sweep", "--g", "0.1", "--w-over-d", "0.5:3.0:0.5", "--runs", "4", "--n", "40"]
    args += ["--workers", "1", "--out", str(tmp_path)]
    assert main([*args, "--adaptive", "--target-ci", "0.1", "--batch", "2"]) == 0
    err = capsys.readouterr().err
    assert "batch 1: 1.5#0, 1.5#1" in err and "stopped: run budget: 4 runs" in err
    assert len(tables.read_table(tmp_path / "trials.csv", "trials")) == 4
    assert main([*args, "--target-ci", "0.1"]) == 2
    assert "add --adaptive" in capsys.readouterr().err
    assert main([*args, "--adaptive"]) == 2
    assert "needs --target-ci" in capsys.readouterr().err


def test_resume_refuses_runs_made_with_another_time_step(tmp_path):
    s = AdaptiveSpec(g=0.1, grid=(0.5, 1.5, 3.0), start=1.5, batch=1, n=40, seed=3)
    run_adaptive(s, tmp_path, target_ci=1e-6, max_runs=1, workers=1)
    path = tmp_path / "trials.csv"
    rows = pd.read_csv(path)
    assert rows["dt"].tolist() == [0.1]
    rows.assign(dt=0.05).to_csv(path, index=False)
    with pytest.raises(ParameterError, match=r"used dt = 0\.05, the simulator now gives 0\.1"):
        run_adaptive(s, tmp_path, target_ci=1e-6, max_runs=2, workers=1)
