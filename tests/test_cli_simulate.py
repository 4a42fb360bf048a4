"""``clogkit simulate``: JSON row, output folder, errors."""

from __future__ import annotations

import json

import pytest

from clogkit import tables
from clogkit.cli.main import main
from clogkit.sim.run import load_run


def test_json_prints_the_trial_row(capsys):
    status = main(
        ["simulate", "--g", "0.1", "--w-over-d", "4", "--n", "50", "--seed", "3", "--json"]
    )
    assert status == 0
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1
    row = json.loads(out[0])
    for column in [*tables.columns("trials"), "g_over_f0", "f0", "seed", "dt", "steps"]:
        assert column in row
    assert row["outcome"] == "drained" and row["n_initial"] == 50 and row["seed"] == 3


def test_out_writes_every_file_and_the_run_loads_back(tmp_path, capsys):
    out = tmp_path / "run"
    status = main(
        [
            "simulate",
            "--g",
            "0.1",
            "--w-over-d",
            "0.5",
            "--n",
            "40",
            "--angle",
            "40",
            "--out",
            str(out),
            "--trajectory",
            "--every",
            "100",
            "--max-time",
            "300",
        ]
    )
    assert status == 0
    text = capsys.readouterr().out
    assert "unfinished" in text and str(out) in text
    for name in (
        "trial.json",
        "final.parquet",
        "contacts.parquet",
        "speeds.csv",
        "trajectory.parquet",
    ):
        assert (out / name).is_file()
    meta = json.loads((out / "trial.json").read_text())
    assert meta["trial_row"]["hopper_angle_deg"] == 40.0
    assert meta["parameters"]["trajectory_every"] == 100
    tables.read_table(out / "trajectory.parquet", kind="trajectory")
    run = load_run(out)
    assert run.trial_row["outcome"] == "unfinished"
    assert sorted(run.trajectory["t"].unique()) == pytest.approx(list(range(0, 301, 10)))


@pytest.mark.parametrize(
    ("args", "word"),
    [
        (["--g", "0", "--w-over-d", "1"], "g"),
        (["--g", "-1", "--w-over-d", "1"], "g"),
        (["--g", "0.1", "--w-over-d", "0"], "--w-over-d"),
        (["--g", "0.1", "--w-over-d", "1", "--n", "0"], "n"),
        (["--g", "0.1", "--w-over-d", "1", "--angle", "90"], "wall_angle"),
        (["--g", "0.1", "--w-over-d", "1", "--angle", "-5"], "wall_angle"),
        (["--g", "0.1", "--w-over-d", "1", "--trajectory"], "--out"),
        (["--g", "0.1", "--w-over-d", "1", "--dt", "100"], "stability bound"),
        (["--g", "0.1", "--w-over-d", "1e9", "--n", "5"], "cells"),
        (["--g", "1e9", "--w-over-d", "2"], "outside the bubble model"),
    ],
)
def test_bad_parameters_are_one_line_errors(args, word, capsys):
    assert main(["simulate", *args]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and word in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--dt", "100", "--w-over-d", "1"], ("dt = 100", "stability bound", "use dt <=")),
        (["--w-over-d", "1e9", "--n", "5"], ("--w-over-d = 1e+09", "cells", "GiB")),
    ],
)
def test_unstable_or_absurd_runs_answer_at_once_with_one_line(tmp_path, args, words):
    # The two cases: dt = 100 used to "drain" 800 droplets through the walls, and
    # w/d = 1e9 hung building its placement grid. Both are refused before any step (the
    # timeout only guards against a hang), and no output folder is made.
    import subprocess
    import sys

    out = tmp_path / "run"
    result = subprocess.run(
        [
            sys.executable,
            "-m",
            "clogkit.cli.main",
            "simulate",
            "--g",
            "0.1",
            *args,
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    err = result.stderr.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert all(word in err for word in words), err
    assert not out.exists()


def _sim_option_declarations(command):
    from clogkit.cli._sim_options import SIM_FIELDS

    return {
        p.name: (tuple(p.opts), type(p.type).__name__, p.default)
        for p in command.params
        if p.name in SIM_FIELDS
    }


def test_simulate_and_sweep_declare_the_model_options_once():
    from clogkit.cli import simulate, sweep
    from clogkit.cli._sim_options import SIM_FIELDS

    ours = _sim_option_declarations(simulate.command)
    assert set(ours) == set(SIM_FIELDS)
    assert ours == _sim_option_declarations(sweep.command)
    # left out, every one is None: SimParams decides
    assert {default for _, _, default in ours.values()} == {None}


@pytest.mark.parametrize("command", ["simulate", "sweep"])
def test_stop_and_wall_force_are_choices_of_the_model_in_both_commands(command, tmp_path, capsys):
    from clogkit.sim.model import STOP_RULES, WALL_FORCES

    base = ["--g", "0.1", "--w-over-d", "3"]
    if command == "sweep":
        base += ["--runs", "1", "--out", str(tmp_path / "sweep")]
    for flag, allowed in (("--stop", STOP_RULES), ("--wall-force", WALL_FORCES)):
        assert main([command, *base, flag, "bogus"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and flag in err
        assert all(repr(value) in err for value in allowed)
    assert not (tmp_path / "sweep").exists()
    assert main([command, "--help"]) == 0
    shown = " ".join(capsys.readouterr().out.split())
    assert "[default: exact]" in shown and "[default: 800]" in shown
