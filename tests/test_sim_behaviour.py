"""Behaviour of whole bubble-model runs: protocol, outcomes, outputs, determinism."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from clogkit import tables
from clogkit.errors import ParameterError
from clogkit.sim.model import SimParams
from clogkit.sim.run import load_run, run_simulation

EXTRA_COLUMNS = ["g_over_f0", "f0", "seed", "dt", "steps", "wall_force", "stop"]


@pytest.fixture(scope="module")
def clogged_run():
    return run_simulation(SimParams(g=0.1, w_over_d=0.5, n=100, seed=0))


@pytest.fixture(scope="module")
def drained_run():
    return run_simulation(SimParams(g=0.1, w_over_d=4.0, n=100, seed=0, trajectory_every=200))


@pytest.mark.xdist_group("sim_behaviour_runs")
def test_small_exit_clogs_behind_a_one_droplet_arch(clogged_run):
    row = clogged_run.trial_row
    assert row["outcome"] == "clogged" and row["clogged"] is True
    assert row["arch_size"] == 1
    assert 0 < row["n_remaining"] < 100
    assert clogged_run.info["stop_reason"] == "exact"
    # The exact criterion: the last speed row is below 1e-10 rho g / c.
    speeds = clogged_run.speeds
    assert speeds["max_speed"].iat[-1] < 1e-10 * 0.1
    assert speeds["n_left"].iat[-1] == row["n_remaining"]
    # The arch droplet touches both inclined walls and sits at the exit.
    arch = clogged_run.final[clogged_run.final["in_arch"]]
    assert len(arch) == 1 and abs(arch["y"].iat[0]) < 1.0
    walls = clogged_run.contacts.query("kind == 'wall' and i == @arch.index[0]")
    assert set(walls["wall"]) == {"left_wall", "right_wall"}


@pytest.mark.xdist_group("sim_behaviour_runs")
def test_wide_exit_drains(drained_run):
    row = drained_run.trial_row
    assert row["outcome"] == "drained" and row["clogged"] is False
    assert row["arch_size"] == 0 and row["n_remaining"] == 0
    assert not drained_run.final["in_hopper"].any()
    assert len(drained_run.contacts) == 0
    n_left = drained_run.speeds["n_left"].to_numpy()
    assert n_left[0] == 100 and n_left[-1] == 0 and np.all(np.diff(n_left) <= 0)
    assert np.all(np.diff(drained_run.speeds["t"].to_numpy()) > 0)


@pytest.mark.xdist_group("sim_behaviour_runs")
def test_trial_row_meets_the_trials_contract(clogged_run, drained_run):
    for run in (clogged_run, drained_run):
        row = run.trial_row
        df = pd.DataFrame([row])
        tables.validate(df, "trials")
        for column in [*tables.columns("trials"), *EXTRA_COLUMNS]:
            assert column in row
        assert row["kind"] == "simulation" and row["material"] == "bubble-model"
        assert row["length_unit"] == "R" and row["hopper_angle_deg"] == 34.0
        assert row["d"] == pytest.approx(2 * run.final["r"].mean())
        assert row["w"] == pytest.approx(2 * row["w_over_d"])
        assert row["t_end"] == pytest.approx(row["steps"] * row["dt"])
        assert row["wall_force"] == "corner" and row["stop"] == "exact"


def test_same_seed_gives_the_identical_run_and_another_seed_does_not():
    params = SimParams(g=0.1, w_over_d=4.0, n=60, seed=5)
    first, second = run_simulation(params), run_simulation(params)
    assert first.trial_row == second.trial_row
    pd.testing.assert_frame_equal(first.final, second.final)
    pd.testing.assert_frame_equal(first.speeds, second.speeds)
    other = run_simulation(SimParams(g=0.1, w_over_d=4.0, n=60, seed=6))
    assert not np.array_equal(other.final["r"], first.final["r"])


def test_max_time_gives_an_unfinished_run():
    res = run_simulation(SimParams(g=0.1, w_over_d=0.5, n=60, seed=1, max_time=50.0))
    row = res.trial_row
    assert row["outcome"] == "unfinished"
    assert row["clogged"] is None and row["arch_size"] is None
    assert row["t_end"] == pytest.approx(50.0) and row["steps"] == 500
    assert row["n_remaining"] == 60
    tables.validate(pd.DataFrame([row]), "trials")


@pytest.mark.xdist_group("sim_behaviour_runs")
def test_trajectory_is_sampled_every_k_steps_with_droplets_still_present(drained_run):
    traj = drained_run.trajectory
    tables.validate(traj, "trajectory")
    times = np.unique(traj["t"])
    dt = drained_run.trial_row["dt"]
    assert times[0] == 0.0 and times[-1] < drained_run.trial_row["t_end"] + 1e-9
    assert np.allclose(np.diff(times)[:-1], 200 * dt)
    assert traj.groupby("t").size().iat[0] == 100
    # Removed droplets never reappear.
    last_seen = traj.groupby("particle")["t"].max()
    counts = traj.groupby("particle").size()
    assert np.all(counts.to_numpy() == np.round(last_seen.to_numpy() / (200 * dt)) + 1)


@pytest.mark.xdist_group("sim_behaviour_runs")
def test_contacts_table_forces_follow_the_force_laws(clogged_run):
    contacts = clogged_run.contacts
    final = clogged_run.final.set_index("particle")
    pairs = contacts[contacts["kind"] == "pair"]
    assert len(pairs) > 50
    d = np.hypot(pairs["x_i"] - pairs["x_j"], pairs["y_i"] - pairs["y_j"]).to_numpy()
    s = final.loc[pairs["i"], "r"].to_numpy() + final.loc[pairs["j"], "r"].to_numpy()
    assert np.allclose(pairs["force"], 1.0 * (1 - d / s))
    assert np.all(pairs["i"].to_numpy() < pairs["j"].to_numpy())
    walls = contacts[contacts["kind"] == "wall"]
    h = np.hypot(walls["x_i"] - walls["x_j"], walls["y_i"] - walls["y_j"]).to_numpy()
    r = final.loc[walls["i"], "r"].to_numpy()
    assert np.all(h < r) and np.allclose(walls["force"], 1.0 / h - 1.0 / r)
    assert np.all(walls["j"] == -1)


@pytest.mark.xdist_group("sim_behaviour_runs")
def test_write_and_load_run_round_trip(tmp_path, drained_run):
    out = drained_run.write(tmp_path / "run")
    names = {p.name for p in out.iterdir()}
    assert {
        "trial.json",
        "final.parquet",
        "contacts.parquet",
        "speeds.csv",
        "trajectory.parquet",
    } <= names
    back = load_run(out)
    assert back.trial_row == drained_run.trial_row
    assert back.params == drained_run.params and back.hopper == drained_run.hopper
    pd.testing.assert_frame_equal(back.final, drained_run.final, check_dtype=False)
    pd.testing.assert_frame_equal(
        back.trajectory.reset_index(drop=True), drained_run.trajectory, check_dtype=False
    )
    assert tables.read_provenance(out / "final.parquet")["parameters"]["g"] == 0.1


@pytest.mark.slow
def test_arch_early_stop_gives_the_same_outcome_as_the_exact_criterion():
    # Seeds on both sides of the clogging transition of a 100-droplet pile at g/F0 = 0.1.
    outcomes = {"clogged": 0, "drained": 0}
    for w_over_d in (0.8, 0.85):
        for seed in range(5):
            exact = run_simulation(SimParams(g=0.1, w_over_d=w_over_d, n=100, seed=seed))
            early = run_simulation(
                SimParams(g=0.1, w_over_d=w_over_d, n=100, seed=seed, stop="arch")
            )
            for key in ("outcome", "n_remaining", "arch_size"):
                assert early.trial_row[key] == exact.trial_row[key], (w_over_d, seed, key)
            assert early.trial_row["t_end"] <= exact.trial_row["t_end"]
            outcomes[exact.trial_row["outcome"]] += 1
    assert outcomes["clogged"] >= 3 and outcomes["drained"] >= 3


def test_normal_wall_reading_is_recorded_and_acts():
    # Same seed, both readings: the pile ends differently, and in the normal run every
    # wall contact of a droplet above the exit line pushes along that wall's normal.
    from clogkit.sim import kernels

    base = {"g": 0.1, "w_over_d": 0.75, "n": 40, "seed": 2}
    corner = run_simulation(SimParams(**base))
    normal = run_simulation(SimParams(**base, wall_force="normal"))
    assert normal.trial_row["wall_force"] == "normal"
    assert corner.trial_row["wall_force"] == "corner"
    assert not np.allclose(normal.final[["x", "y"]], corner.final[["x", "y"]])
    final, hopper = normal.final, normal.hopper
    # writable copies, as clogkit passes them (numba compiles again for read-only views)
    x, y, r = (np.array(final[c], dtype=float) for c in ("x", "y", "r"))
    alive = np.array(final["in_hopper"], dtype=bool)
    _, walls = kernels.contact_forces(
        x, y, r, alive, hopper.segments, hopper.inward_normals, kernels.WALL_NORMAL, 0.0, 1.0
    )
    assert len(walls) > 5
    for i, k, _, _, fx, fy, mag in walls:
        if y[int(i)] > 0.0:
            assert np.allclose([fx, fy], mag * hopper.inward_normals[int(k)], atol=1e-12)


def test_hopper_holds_the_pile_and_has_a_lid():
    # The lid: with gravity reversed the droplets pack against it and none passes it
    # (the state right after the relaxation is the final state of a run stopped at once).
    params = SimParams(g=0.1, w_over_d=0.6, n=200, seed=4)
    start = run_simulation(params.__class__(**{**params.to_dict(), "max_time": 0.1}))
    hopper = start.hopper
    assert hopper.lid and hopper.box_height > 0
    top = (start.final["y"] + start.final["r"]).to_numpy()
    assert start.final["y"].max() < hopper.top_y - 0.5  # centres held below the lid
    assert top.max() > hopper.top_y - 0.1  # packed against it (touching or pressing)
    assert start.final["in_hopper"].all()
    # The funnel: once the pile has settled on a clog, it lies inside the funnel (what the
    # sizing is for: the pile's weight presses on the exit as in the experiments).
    clogged = run_simulation(params)
    assert clogged.trial_row["outcome"] == "clogged"
    left = clogged.final[clogged.final["in_hopper"]]
    assert left["y"].max() < hopper.funnel_height
    assert hopper.contains(left[["x", "y"]].to_numpy()).all()
    # and the start box really is above the funnel: the relaxed pile lies in it
    assert start.final["y"].min() > hopper.funnel_height


def test_a_missing_wall_stops_the_run_with_the_invariant_error():
    from clogkit.sim.run import InvariantError

    params = SimParams(g=0.1, w_over_d=0.8, n=100, seed=1)
    for wall, where in (("left_wall", "left_wall"), ("lid", "lid")):
        with pytest.raises(InvariantError, match=f"beyond the {where}.*Reduce dt"):
            run_simulation(params, _without_walls=(wall,))
    # the same run with every wall completes
    assert run_simulation(params).trial_row["outcome"] in ("clogged", "drained")


def test_invariants_catch_a_droplet_that_leaves_outside_the_exit():
    from clogkit.sim.run import check_invariants

    hopper = SimParams(g=0.1, w_over_d=1.0).hopper()
    (xl, _), (xr, _) = hopper.exit_corners
    x = np.array([0.0, xr + 3.0, 0.0])
    y = np.array([5.0, -1.5, -1.2])
    r = np.ones(3)
    alive = np.array([True, False, False])
    assert check_invariants(x, y, r, alive, np.array([False, False, True]), hopper) is None
    i, what = check_invariants(x, y, r, alive, np.array([False, True, True]), hopper)
    assert i == 1 and "outside the exit" in what
    x_out = np.array([xl - 10.0])
    i, what = check_invariants(x_out, np.array([3.0]), r[:1], alive[:1], ~alive[:1], hopper)
    assert i == 0 and "left_wall" in what
    i, what = check_invariants(
        np.array([np.nan]), np.array([3.0]), r[:1], alive[:1], ~alive[:1], hopper
    )
    assert "non-finite" in what


def test_dt_above_the_stability_bound_is_refused_with_the_bound():
    params = SimParams(g=0.1, w_over_d=1.0)
    bound = params.dt_bound
    assert 0.1 < bound < 2.0
    with pytest.raises(ParameterError, match=rf"stability bound {bound:.3g}.*dt <= {bound:.3g}"):
        SimParams(g=0.1, w_over_d=1.0, dt=100.0)
    with pytest.raises(ParameterError, match="stability bound"):
        SimParams(g=0.1, w_over_d=1.0, dt=1.01 * bound)
    assert SimParams(g=0.1, w_over_d=1.0, dt=0.99 * bound).time_step == 0.99 * bound
    # stiffer contacts and less drag lower the bound
    assert SimParams(g=0.1, w_over_d=1.0, f0=4.0).dt_bound < bound / 3
    assert SimParams(g=0.1, w_over_d=1.0, c=0.25).dt_bound < bound / 2


def test_a_chamber_far_larger_than_its_pile_is_refused_with_the_estimate():
    with pytest.raises(ParameterError, match=r"w_over_d = 1e\+09 .* cells \(.* GiB\)"):
        SimParams(g=0.1, w_over_d=1e9, n=5)
    with pytest.raises(ParameterError, match=r"n = 1000000000000 .* GiB of memory"):
        SimParams(g=0.1, w_over_d=1.0, n=10**12)
    SimParams(g=0.1, w_over_d=100.0, n=5)  # wide, but nothing unreasonable


def test_g_over_f0_is_the_model_parameter_rho_g_r2_over_f0():
    from clogkit.analysis.softness import bubble_delta_over_d

    heavy = SimParams(g=0.1, w_over_d=2.0, n=20, rho=2.0, radius_mean=2.0, radius_sd=0.2)
    assert heavy.g_over_f0 == pytest.approx(0.8)  # rho g <R>^2 / F0 = 2 * 0.1 * 4
    res = run_simulation(heavy)
    row = res.trial_row
    assert row["g_over_f0"] == pytest.approx(0.8)
    assert row["trial"].startswith("sim-g0.8-")
    # delta/d follows the row's parameter: the same as a run at g = 0.8, rho = <R> = 1
    same = SimParams(g=0.8, w_over_d=2.0, n=20, radius_sd=0.1)
    assert bubble_delta_over_d(row["g_over_f0"]) == pytest.approx(
        bubble_delta_over_d(same.g_over_f0)
    )
    # the time-step rule reads the model parameter too: g/F0 = 5e-5 alone would pick the
    # paper's low-gravity step, rho g <R>^2 / F0 = 4e-4 does not
    light = SimParams(g=5e-5, w_over_d=2.0, n=20, rho=2.0, radius_mean=2.0, radius_sd=0.0)
    assert light.g_over_f0 == pytest.approx(4e-4)
    assert light.time_step == pytest.approx(0.1 * 2.0**3)


def test_trial_row_records_whether_the_relaxation_converged():
    done = run_simulation(SimParams(g=0.1, w_over_d=4.0, n=30, seed=1))
    assert done.trial_row["relaxed"] is True
    capped = run_simulation(SimParams(g=0.1, w_over_d=4.0, n=30, seed=1, relax_max_time=1.0))
    assert capped.trial_row["relaxed"] is False
    assert capped.info["relaxed"] is False


@pytest.mark.parametrize(
    ("kwargs", "word"),
    [
        ({"w_over_d": 0.0}, "w_over_d"),
        ({"w_over_d": -1.0}, "w_over_d"),
        ({"g": 0.0}, "g"),
        ({"g": -0.1}, "g"),
        ({"n": 0}, "n"),
        ({"wall_angle_deg": 0.0}, "wall_angle"),
        ({"wall_angle_deg": 90.0}, "wall_angle"),
        ({"wall_angle_deg": 120.0}, "wall_angle"),
        ({"wall_force": "sideways"}, "wall_force"),
        ({"stop": "never"}, "stop"),
        ({"dt": 0.0}, "dt"),
        ({"f0": float("nan")}, "f0"),
        # outside the model's g/F0 << 1 (rho g <R>^2 / F0, whichever factor makes it)
        ({"g": 1.0}, "outside the bubble model"),
        ({"g": 1e9}, "g/F0 = rho g <R>\\^2 / F0 = 1e\\+09"),
        ({"g": 0.3, "rho": 2.0, "radius_mean": 2.0}, "g/F0 = rho g <R>\\^2 / F0 = 2.4 "),
        ({"g": 0.1, "f0": 0.05}, "outside the bubble model"),
    ],
)
def test_bad_parameters_are_a_clear_error(kwargs, word):
    base = {"g": 0.1, "w_over_d": 1.0}
    with pytest.raises(ParameterError, match=word):
        SimParams(**{**base, **kwargs})


def test_default_time_step_follows_the_paper_within_the_stability_bound():
    assert SimParams(g=0.1, w_over_d=1.0).time_step == 0.1
    assert SimParams(g=1e-3, w_over_d=1.0).time_step == 0.1
    # The paper's 1.0 at g = 1e-4 for equal droplets (bound 2.785 for R = 1) ...
    assert SimParams(g=1e-4, w_over_d=1.0, radius_sd=0.0).time_step == 1.0
    # ... capped where the smallest droplet of a polydisperse pile would be unstable
    low = SimParams(g=1e-4, w_over_d=1.0)
    assert low.time_step == low.dt_bound < 1.0
    assert SimParams(g=1e-4, w_over_d=1.0, dt=0.3).time_step == 0.3
