"""The analysis commands: pclog, softness, collapse, plot."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from clogkit import tables
from clogkit.cli.main import main
from clogkit.hopper import Hopper
from clogkit.sim.run import run_reference

SAMPLE = Path(__file__).resolve().parents[1] / "sample_data"
TABLE1 = SAMPLE / "paper_table1_emulsion_pclog.csv"


def make_run_dir(path, *, g_over_f0=0.01, f0=1.0, seed=0, with_g=True):
    """A small synthetic clogged run in the agreed run-folder format.

    Droplets (R ≈ 1) sit on a triangular lattice in a w/d = 1.5 hopper, more squeezed
    toward the exit; contact forces follow the bubble model's laws in the model's units
    (pairs F0 (1 − dist/(R_i + R_j)), walls F0 (1/h − 1/R)); speeds fall freely, flow,
    then decay. trial.json has the simulator's layout (trial_row, parameters, hopper).
    """
    path = Path(path)
    path.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    hopper = Hopper(exit_width=3.0, wall_angle_deg=34.0, funnel_height=14.0)
    xy, radii = [], []
    y = 0.9
    for row in range(8):
        spacing = 1.95 + 0.006 * row
        offset = 0.0 if row % 2 == 0 else spacing / 2
        for x in np.arange(-12.0, 12.0, spacing) + offset:
            r = 1.0 + rng.normal(0.0, 0.03)
            if hopper.signed_distances([[x, y]]).min() > 0.96 * r:
                xy.append((x, y))
                radii.append(r)
        y += spacing * np.sqrt(3) / 2
    xy = np.array(xy)
    radii = np.array(radii)
    n = len(xy)
    lowest = xy[:, 1] == xy[:, 1].min()
    final = pd.DataFrame(
        {
            "particle": np.arange(n),
            "x": xy[:, 0],
            "y": xy[:, 1],
            "r": radii,
            "vx": 0.0,
            "vy": 0.0,
            "in_hopper": True,
            "in_arch": lowest,
        }
    )
    gone = pd.DataFrame(
        {
            "particle": [n, n + 1],
            "x": [0.3, -0.4],
            "y": [-6.0, -12.0],
            "r": [1.0, 1.0],
            "vx": 0.0,
            "vy": [-0.01, -0.01],
            "in_hopper": False,
            "in_arch": False,
        }
    )
    final = pd.concat([final, gone], ignore_index=True)
    rows = []
    for i in range(n):
        for j in range(i + 1, n):
            dist = np.hypot(*(xy[j] - xy[i]))
            if dist < radii[i] + radii[j]:
                force = f0 * (1.0 - dist / (radii[i] + radii[j]))
                rows.append(("pair", i, j, "", *xy[i], *xy[j], force))
        closest, distance = hopper.closest_points(xy[i : i + 1])
        for k, name in enumerate(hopper.segment_names):
            h = distance[0, k]
            if h < radii[i]:
                force = f0 * (1.0 / h - 1.0 / radii[i])
                rows.append(("wall", i, -1, name, *xy[i], *closest[0, k], force))
    contacts = pd.DataFrame(
        rows, columns=["kind", "i", "j", "wall", "x_i", "y_i", "x_j", "y_j", "force"]
    )
    t = np.arange(0.0, 3000.0, 5.0)
    g = g_over_f0 * f0  # rho = <R> = 1
    max_speed = np.where(t < 200, g, g * (2.0 + 0.6 * rng.random(t.size)))
    mean_speed = np.where(t < 200, g, g * (0.4 + 0.2 * rng.random(t.size)))
    decay = np.exp(-(t - 1500.0) / 60.0)
    max_speed = np.where(t >= 1500, np.maximum(2 * g * decay, 1e-15), max_speed)
    mean_speed = np.where(t >= 1500, np.maximum(0.3 * g * decay, 1e-16), mean_speed)
    n_left = np.where(t < 200, 800, np.maximum(800 - (t - 200) * 366 / 1300, 434)).astype(int)
    pd.DataFrame(
        {"t": t, "max_speed": max_speed, "mean_speed": mean_speed, "n_left": n_left}
    ).to_csv(path / "speeds.csv", index=False)
    final.to_parquet(path / "final.parquet")
    contacts.to_parquet(path / "contacts.parquet")
    row = {
        "trial": "synthetic-0",
        "outcome": "clogged",
        "w_over_d": 1.5,
        "w": 3.0,
        "hopper_angle_deg": 34.0,
        "f0": f0,
    }
    parameters = {
        "w_over_d": 1.5,
        "f0": f0,
        "rho": 1.0,
        "c": 1.0,
        "radius_mean": 1.0,
        "clog_speed": 1e-10,
    }
    if with_g:
        row["g_over_f0"] = g_over_f0
        parameters["g"] = g
    trial = {"trial_row": row, "parameters": parameters, "hopper": hopper.to_dict()}
    (path / "trial.json").write_text(json.dumps(trial))
    return path


def _trials_csv(path, series, hydrogel=None):
    """Trials per series key; ``hydrogel`` maps a key to its columns instead of g/F0."""
    rows = []
    for g, points in series.items():
        for w, n_clog, n_drain in points:
            for outcome in ["clogged"] * n_clog + ["drained"] * n_drain:
                rows.append(
                    {
                        "trial": f"t{len(rows)}",
                        "source": "synthetic",
                        "kind": "simulation",
                        "material": "bubble-model",
                        "outcome": outcome,
                        "n_initial": 800,
                        "n_remaining": 0,
                        "clogged": outcome == "clogged",
                        "arch_size": 0,
                        "t_end": 1.0,
                        "d": 2.0,
                        "d_std": 0.2,
                        "w": 2 * w,
                        "w_over_d": w,
                        "hopper_angle_deg": 34.0,
                        "length_unit": "R",
                        **(hydrogel[g] if hydrogel else {"g_over_f0": g, "f0": 1.0}),
                    }
                )
    rows.append({**rows[0], "trial": "late", "outcome": "unfinished", "clogged": None})
    tables.write_table(pd.DataFrame(rows), path, kind="trials")
    return path


def test_hydrogel_trials_to_collapse_plot(tmp_path, capsys):
    hydrogel = {"kind": "experiment", "material": "hydrogel", "length_unit": "mm"}
    softness = {
        90: {**hydrogel, "tilt_deg": 90.0, "delta_over_d": 0.0061},
        10: {**hydrogel, "tilt_deg": 10.0, "delta_over_d": 0.0019},
    }
    trials = _trials_csv(
        tmp_path / "hydrogel.csv",
        {
            90: [(1.6, 18, 2), (1.8, 9, 11), (2.0, 1, 19)],
            10: [(2.2, 18, 2), (2.4, 10, 10), (2.6, 2, 18)],
        },
        hydrogel=softness,
    )
    assert main(["pclog", str(trials), "--by", "tilt_deg", "--out", str(tmp_path)]) == 0
    fits = pd.read_csv(tmp_path / "fits.csv")
    assert sorted(fits["delta_over_d"]) == [0.0019, 0.0061]  # carried from the trials
    out = tmp_path / "collapse.png"
    assert main(["collapse", "--experiments", str(tmp_path / "fits.csv"), "--out", str(out)]) == 0
    assert "experiment: δ/d = 0.0019, a = 2.4" in capsys.readouterr().out
    assert out.stat().st_size > 0


def test_pclog_on_paper_table1_both_methods(json_lines, tmp_path, capsys):
    assert (
        main(
            [
                "pclog",
                str(TABLE1),
                "--method",
                "both",
                "--n-boot",
                "300",
                "--out",
                str(tmp_path),
                "--json",
            ]
        )
        == 0
    )
    out = capsys.readouterr()
    records = json_lines(out.out)
    assert [r["method"] for r in records] == ["ls", "mle"]
    for record in records:
        assert round(record["a"], 2) == 1.37
        assert record["a_lo"] < record["a"] < record["a_hi"]
        assert {"a", "a_lo", "a_hi", "b", "b_lo", "b_hi", "method"} <= set(record)
    assert out.out.strip().count("\n") == 1  # stdout holds only the JSON lines
    for name in ("pclog.csv", "fits.csv", "pclog.png", "pclog.csv.meta.json"):
        assert (tmp_path / name).stat().st_size > 0
    tables.read_table(tmp_path / "pclog.csv", "pclog")
    fits = tables.read_table(tmp_path / "fits.csv", "fits")
    assert len(fits) == 2


def test_pclog_on_trials_by_condition(json_lines, tmp_path, capsys):
    trials = _trials_csv(
        tmp_path / "trials.csv",
        {
            0.01: [(1.5, 19, 1), (1.8, 11, 9), (2.1, 2, 18)],
            0.001: [(2.2, 18, 2), (2.5, 9, 11), (2.8, 1, 19)],
        },
    )
    assert (
        main(
            [
                "pclog",
                str(trials),
                "--by",
                "g_over_f0",
                "--method",
                "mle",
                "--out",
                str(tmp_path / "out"),
                "--json",
            ]
        )
        == 0
    )
    out = capsys.readouterr()
    records = json_lines(out.out)
    assert sorted(r["g_over_f0"] for r in records) == [0.001, 0.01]
    assert all(r["method"] == "mle" and r["ci_method"] == "profile" for r in records)
    assert "skipped 1 unfinished" in out.err
    by_g = {r["g_over_f0"]: r for r in records}
    assert by_g[0.01]["a"] < by_g[0.001]["a"]
    # Human-readable summary without --json.
    assert main(["pclog", str(trials), "--by", "g_over_f0", "--out", str(tmp_path / "o2")]) == 0
    text = capsys.readouterr().out
    assert "g/F0 = 0.01: ls a = " in text and "skipped 1 unfinished" in text


def test_pclog_degenerate_series_is_a_one_line_error(tmp_path, capsys):
    trials = _trials_csv(tmp_path / "trials.csv", {0.01: [(1.0, 10, 0), (1.2, 10, 0)]})
    assert main(["pclog", str(trials), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "all 20 trials clogged" in err
    assert err.strip().splitlines()[-1].startswith("clogkit: error:")
    assert (tmp_path / "out" / "pclog.csv").exists()  # the counts are still written


def test_pclog_rejects_other_tables(tmp_path, capsys):
    other = tmp_path / "other.csv"
    pd.DataFrame({"x": [1.0]}).to_csv(other, index=False)
    assert main(["pclog", str(other), "--out", str(tmp_path)]) == 2
    assert "neither a per-trial table" in capsys.readouterr().err


def test_softness_commands(json_lines, capsys):
    assert (
        main(
            [
                "softness",
                "hertz",
                "--E",
                "140kPa",
                "--nu",
                "0.27",
                "--d",
                "13.1mm",
                "--rho",
                "1000",
                "--tilt",
                "90",
                "--tilt",
                "10",
                "--json",
            ]
        )
        == 0
    )
    records = json_lines(capsys.readouterr().out)
    assert [round(r["delta_over_d"], 4) for r in records] == [0.0061, 0.0019]
    assert (
        main(
            [
                "softness",
                "hertz",
                "--E",
                "70GPa",
                "--nu",
                "0.22",
                "--d",
                "400um",
                "--rho",
                "2.6g/cm3",
                "--g-factor",
                "20",
            ]
        )
        == 0
    )
    assert "δ/d = 1.33e-06" in capsys.readouterr().out
    assert main(["softness", "bubble", "--g-over-f0", "0.01", "--json"]) == 0
    record = json_lines(capsys.readouterr().out)[0]
    assert record["delta_over_d"] == pytest.approx(0.02) and record["convention"] == "paper"
    assert main(["softness", "bubble", "--g-over-f0", "0.01", "--convention", "model"]) == 0
    assert "model's self-weight deformation" in capsys.readouterr().out
    assert (
        main(["softness", "hertz", "--E", "140", "--nu", "0.27", "--d", "13.1mm", "--rho", "1000"])
        == 2
    )
    assert "has no unit" in capsys.readouterr().err
    # a modulus in Pa for kPa: δ/d = 0.61, no softness but an error naming the inputs
    hertz = ["softness", "hertz", "--E", "140Pa", "--nu", "0.27", "--d", "13.1mm"]
    assert main([*hertz, "--rho", "1000"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "small-deformation range" in err and "E = 140 Pa" in err


def test_collapse_from_sample_fits(tmp_path, capsys):
    out = tmp_path / "collapse.png"
    assert (
        main(
            [
                "collapse",
                "--experiments",
                str(SAMPLE / "paper_hydrogel_fits.csv"),
                "--simulations",
                str(SAMPLE / "paper_simulation_fits.csv"),
                "--out",
                str(out),
                "--table",
                str(tmp_path / "collapse.csv"),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "simulation: δ/d = 0.02, a = 1.83" in text
    assert "paper's convention" in text
    assert out.stat().st_size > 0
    points = pd.read_csv(tmp_path / "collapse.csv")
    assert sorted(points["kind"].unique()) == ["experiment", "simulation"]
    assert (
        main(
            [
                "collapse",
                "--simulations",
                str(SAMPLE / "paper_simulation_fits.csv"),
                "--convention",
                "model",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert "simulation: δ/d = 0.00495, a = 1.83" in capsys.readouterr().out
    # Experiments need their softness.
    assert (
        main(
            [
                "collapse",
                "--experiments",
                str(SAMPLE / "paper_simulation_fits.csv"),
                "--out",
                str(out),
            ]
        )
        == 2
    )
    assert "no delta_over_d column" in capsys.readouterr().err


def test_plot_run_figures(tmp_path, capsys):
    run = make_run_dir(tmp_path / "run")
    assert main(["plot", "speeds", str(run), "--out", str(tmp_path / "speeds.png")]) == 0
    assert main(["plot", "forces", str(run), "--out", str(tmp_path / "forces.png")]) == 0
    assert (tmp_path / "speeds.png").stat().st_size > 0
    assert (tmp_path / "forces.png").stat().st_size > 0
    bare = make_run_dir(tmp_path / "bare", with_g=False)
    capsys.readouterr()
    assert main(["plot", "forces", str(bare), "--out", str(tmp_path / "f.png")]) == 2
    assert "--weight" in capsys.readouterr().err
    assert (
        main(["plot", "forces", str(bare), "--weight", "0.01", "--out", str(tmp_path / "f.png")])
        == 0
    )


def test_run_reference_weight_and_clog_speed():
    simulator = {
        "parameters": {
            "g": 0.1,
            "f0": 10.0,
            "rho": 1.0,
            "c": 1.0,
            "radius_mean": 1.0,
            "clog_speed": 1e-10,
        }
    }
    weight, clog_speed = run_reference(simulator)
    assert weight == pytest.approx(0.1) and clog_speed == pytest.approx(1e-11)
    flat = {"trial_row": {"g_over_f0": 0.01, "f0": 10.0}}
    assert run_reference(flat) == pytest.approx((0.1, 1e-11))
    assert run_reference({"g_over_f0": 0.01}) == pytest.approx((0.01, 1e-12))
    assert run_reference({}) == (None, None)


def test_plot_pclog_redraws_written_tables(tmp_path, capsys):
    assert main(["pclog", str(TABLE1), "--n-boot", "100", "--out", str(tmp_path)]) == 0
    assert (
        main(
            [
                "plot",
                "pclog",
                str(tmp_path / "pclog.csv"),
                "--fits",
                str(tmp_path / "fits.csv"),
                "--errors",
                "poisson",
                "--out",
                str(tmp_path / "again.png"),
            ]
        )
        == 0
    )
    assert main(["plot", "pclog", str(TABLE1), "--out", str(tmp_path / "raw.png")]) == 0
    assert (tmp_path / "again.png").stat().st_size > 0 and (tmp_path / "raw.png").exists()


def test_commands_are_registered(capsys):
    assert main(["--help"]) == 0
    listing = capsys.readouterr().out
    for name in ("pclog", "softness", "collapse", "plot"):
        assert name in listing


def _table1_per_trial(path, *, as_flag=False):
    """The paper's Table I (emulsions) as the smallest per-trial table: w/d and outcome."""
    counts = pd.read_csv(TABLE1)
    rows = []
    for _, point in counts.iterrows():
        k, n = int(point["n_clogged"]), int(point["n_trials"])
        rows += [(point["w_over_d"], True)] * k + [(point["w_over_d"], False)] * (n - k)
    if as_flag:
        table = pd.DataFrame(rows, columns=["w_over_d", "clogged"])
    else:
        table = pd.DataFrame(
            [(w, "clogged" if c else "drained") for w, c in rows], columns=["w_over_d", "outcome"]
        )
    table.to_csv(path, index=False)
    return path


@pytest.mark.parametrize("as_flag", [False, True])
def test_pclog_fits_table1_given_as_a_minimal_per_trial_table(
    json_lines, tmp_path, capsys, as_flag
):
    minimal = _table1_per_trial(tmp_path / "trials.csv", as_flag=as_flag)
    assert list(pd.read_csv(minimal).columns) == (
        ["w_over_d", "clogged"] if as_flag else ["w_over_d", "outcome"]
    )
    args = ["--method", "both", "--n-boot", "200", "--json"]
    assert main(["pclog", str(minimal), *args]) == 0
    from_trials = json_lines(capsys.readouterr().out)
    assert main(["pclog", str(TABLE1), *args]) == 0
    from_counts = json_lines(capsys.readouterr().out)
    assert [r["method"] for r in from_trials] == ["ls", "mle"]
    for mine, theirs in zip(from_trials, from_counts):
        # same fit up to the optimiser tolerance (w/d is a mean of 50 equal floats here)
        assert mine["a"] == pytest.approx(theirs["a"], rel=1e-6)
        assert mine["b"] == pytest.approx(theirs["b"], rel=1e-6)
        assert mine["n_trials"] == theirs["n_trials"] == 300


def test_pclog_names_the_missing_column_of_a_per_trial_table(tmp_path, capsys):
    minimal = _table1_per_trial(tmp_path / "trials.csv")
    assert main(["pclog", str(minimal), "--by", "tilt_deg"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "missing column tilt_deg" in err[0]
    pd.read_csv(minimal).drop(columns="w_over_d").to_csv(tmp_path / "no_w.csv", index=False)
    assert main(["pclog", str(tmp_path / "no_w.csv")]) == 2
    assert "missing column w_over_d" in capsys.readouterr().err
    pd.DataFrame({"w_over_d": [1.0, 1.2], "clogged": ["yes", "perhaps"]}).to_csv(
        tmp_path / "odd.csv", index=False
    )
    assert main(["pclog", str(tmp_path / "odd.csv")]) == 2
    assert "column clogged must be true/false" in capsys.readouterr().err


def test_pclog_without_out_leaves_the_working_directory_unchanged(tmp_path, monkeypatch, capsys):
    minimal = _table1_per_trial(tmp_path / "trials.csv")
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    for extra in ([], ["--json"], ["--method", "mle"]):
        assert main(["pclog", str(minimal), "--n-boot", "100", *extra]) == 0
        out = capsys.readouterr()
        assert "wrote" not in out.out + out.err
    assert sorted(work.iterdir()) == []
    # With --figure only the figure is written, and the command says so.
    assert main(["pclog", str(minimal), "--n-boot", "100", "--figure", "fig.png"]) == 0
    assert "wrote fig.png" in capsys.readouterr().out
    assert sorted(p.name for p in work.iterdir()) == ["fig.png"]
    # With --out the three files (and the provenance sidecars) go there, each named.
    assert main(["pclog", str(minimal), "--n-boot", "100", "--out", "res"]) == 0
    text = capsys.readouterr().out
    written = sorted(p.name for p in (work / "res").iterdir())
    for name in ("pclog.csv", "fits.csv", "pclog.png"):
        assert name in written and f"wrote {Path('res') / name}" in text
    assert sorted(p.name for p in work.iterdir()) == ["fig.png", "res"]


def _two_point_trials(path, condition, *, k=(8, 2), x=(1.0, 1.2), n=10):
    """Per-trial rows at two w/d with k clogs of n: the sigmoid then fits them exactly."""
    rows = []
    for w, clogs in zip(x, k):
        rows += [{"w_over_d": w, "outcome": "clogged", **condition}] * clogs
        rows += [{"w_over_d": w, "outcome": "drained", **condition}] * (n - clogs)
    path.parent.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(rows).to_csv(path, index=False)
    return path


def _profile_limits(x, n, k, a_hat, level=0.95):
    """The centre's profile-likelihood limits by brute force (scipy), for comparison."""
    from scipy.optimize import brentq, minimize_scalar
    from scipy.stats import chi2

    x, n, k = (np.asarray(v, dtype=float) for v in (x, n, k))

    def loglik(a, log_b):
        z = (x - a) / np.exp(log_b)
        return -(k * np.logaddexp(0, z) + (n - k) * np.logaddexp(0, -z)).sum()

    def profile(a):
        return -minimize_scalar(lambda u: -loglik(a, u), bounds=(-12, 3), method="bounded").fun

    target = profile(a_hat) - 0.5 * chi2.ppf(level, 1)
    lo = brentq(lambda a: profile(a) - target, a_hat - 1.0, a_hat)
    hi = brentq(lambda a: profile(a) - target, a_hat, a_hat + 1.0)
    return lo, hi


def test_collapse_fits_results_and_draws_both_error_bars(tmp_path, capsys):
    # A "sweep folder" at g/F0 = 0.05 and a hydrogel trials table at two tilts.
    sweep = tmp_path / "sweepA"
    _two_point_trials(sweep / "trials.csv", {"g_over_f0": 0.05, "f0": 1.0})
    hydro = tmp_path / "hydrogel.csv"
    _two_point_trials(hydro, {"tilt_deg": 90.0})
    extra = _two_point_trials(tmp_path / "h30.csv", {"tilt_deg": 30.0}, x=(2.0, 2.2))
    pd.concat([pd.read_csv(hydro), pd.read_csv(extra)]).to_csv(hydro, index=False)
    table = tmp_path / "points.csv"
    args = ["collapse", "--simulations", str(sweep), "--experiments", str(hydro)]
    args += ["--E", "140kPa", "--E-sd", "14kPa", "--nu", "0.27", "--d", "13.1mm"]
    args += ["--rho", "1000", "--method", "mle", "--table", str(table)]
    args += ["--paper", str(SAMPLE / "paper_simulation_fits.csv")]
    assert main([*args, "--out", str(tmp_path / "c.png")]) == 0
    text = capsys.readouterr().out
    assert f"wrote {table}" in text and "paper's quoted fit, simulation: δ/d = 0.2" in text
    points = pd.read_csv(table)
    mine = points[points["origin"] == "clogkit"]
    assert (
        points[points["origin"] == "quoted"]["source"].str.endswith("paper_simulation_fits.csv")
    ).all()
    # Two points with 8/10 and 2/10 clogged: logit P = (a − x)/b = ±ln 4, so by hand
    # a = (x1 + x2)/2 and b = (x2 − x1)/(2 ln 4).
    b_hand = 0.2 / (2 * np.log(4.0))
    sim = mine[mine["kind"] == "simulation"].iloc[0]
    assert sim["source"] == str(sweep)
    assert sim["a"] == pytest.approx(1.1, abs=1e-7) and sim["b"] == pytest.approx(b_hand, rel=1e-6)
    lo, hi = _profile_limits([1.0, 1.2], [10, 10], [8, 2], 1.1)
    assert sim["a_lo"] == pytest.approx(lo, abs=2e-5) and sim["a_hi"] == pytest.approx(
        hi, abs=2e-5
    )
    assert sim["a_hi"] - 1.1 == pytest.approx(1.1 - sim["a_lo"], abs=2e-5)  # mirror symmetry
    # δ/d of the bubble model in the paper's convention: 2 g/F0, exact (no x bar).
    assert sim["delta_over_d"] == sim["delta_over_d_lo"] == sim["delta_over_d_hi"] == 0.1
    # Hydrogel: Hertz self-weight δ = [π d³ ρ g / (8 E* (d/2)^½)]^(2/3), g = 9.80665 sin θ,
    # E* = E/(1 − ν²); the bar is δ/d at E + σ_E (low) and E − σ_E (high).
    d, rho = 13.1e-3, 1000.0

    def by_hand(e, tilt):
        g = 9.80665 * np.sin(np.radians(tilt))
        e_star = e / (1 - 0.27**2)
        return (np.pi * d**3 * rho * g / (8 * e_star * np.sqrt(d / 2))) ** (2 / 3) / d

    for tilt, centre in ((90.0, 1.1), (30.0, 2.1)):
        row = mine[(mine["kind"] == "experiment") & (mine["tilt_deg"] == tilt)].iloc[0]
        assert row["a"] == pytest.approx(centre, abs=1e-7)
        assert row["delta_over_d"] == pytest.approx(by_hand(140e3, tilt), rel=1e-9)
        assert row["delta_over_d_lo"] == pytest.approx(by_hand(154e3, tilt), rel=1e-9)
        assert row["delta_over_d_hi"] == pytest.approx(by_hand(126e3, tilt), rel=1e-9)
        assert row["source"] == str(hydro)
    # Missing Hertz inputs are named.
    assert main(["collapse", "--experiments", str(hydro), "--E", "140kPa", "--out", "x.png"]) == 2
    assert "also needs --nu, --d, --rho" in capsys.readouterr().err


def test_collapse_error_bars_are_drawn_from_the_limits():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from clogkit.analysis.plots import plot_collapse

    points = pd.DataFrame(
        {
            "delta_over_d": [0.01],
            "delta_over_d_lo": [0.008],
            "delta_over_d_hi": [0.013],
            "a": [2.0],
            "a_lo": [1.9],
            "a_hi": [2.25],
        }
    )
    ax = plot_collapse(points, None, hard_disk_w_over_d=None)
    (container,) = ax.containers
    caps = sorted(
        round(float(v), 6) for line in container.lines[1] for v in np.ravel(line.get_data())
    )
    assert {0.008, 0.013, 1.9, 2.25} <= set(caps)
    plt.close(ax.figure)


def test_an_interval_that_excludes_its_estimate_draws_no_bar():
    """A degenerate bootstrap (every replicate separated) gave a = 2.925 with the
    interval [2.928, 2.928]; matplotlib refuses a negative bar and the collapse plot
    (and `clogkit demo`) crashed. That side draws no bar; the other side still does."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from clogkit.analysis.collapse import error_bars, excludes_estimate
    from clogkit.analysis.plots import plot_collapse

    bars = error_bars([2.925, 2.0], [2.928, 1.9], [2.928, 2.25])
    np.testing.assert_allclose(bars, [[0.0, 0.1], [0.003, 0.25]], atol=1e-12)
    # the demo's test: only a finite limit on the wrong side excludes; open limits do not
    got = excludes_estimate(
        [2.925, 2.0, 2.0, 2.0], [2.928, 1.9, np.nan, 2.1], [2.928, 2.25, 2.2, np.nan]
    )
    assert got.tolist() == [True, False, False, True]
    points = pd.DataFrame(
        {
            "delta_over_d": [1e-4, 1e-3],
            "a": [2.925, 2.0],
            "a_lo": [2.928, 1.9],
            "a_hi": [2.928, 2.25],
        }
    )
    ax = plot_collapse(None, points, hard_disk_w_over_d=None)
    plt.close(ax.figure)


def test_demo_fits_clogkits_sweeps_by_likelihood():
    """The demo's collapse line fits the committed sweeps (results/paper_fig3c) by
    binomial likelihood: the adaptive sweeps put 1-8 runs at each w/d, and the
    least-squares bootstrap had nothing to resample (g/F0 = 1e-4: a = 2.925 with the
    interval [2.928, 2.928], which excludes its own centre). Every sweep's interval now
    holds its centre."""
    from pathlib import Path

    from clogkit.analysis.collapse import excludes_estimate
    from clogkit.demo import _own_sweeps

    folder = Path(__file__).resolve().parents[1] / "results" / "paper_fig3c"
    points = _own_sweeps(folder)
    assert set(points["method"]) == {"mle"}
    assert {0.1, 0.01, 0.001, 0.0001} <= set(points["g_over_f0"].round(12))
    a, lo, hi = (points[c].to_numpy() for c in ("a", "a_lo", "a_hi"))
    assert not excludes_estimate(a, lo, hi).any()
    assert np.all(hi - lo > 0)
