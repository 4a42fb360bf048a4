"""Sweeps: Dask workers, identical rows for any worker count, kill-safety, scheduler."""

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

import clogkit.progress as progress_module
from clogkit import tables
from clogkit.errors import ClogkitWarning, ParameterError
from clogkit.sim.sweep import (
    LOG_FILE,
    SweepSpec,
    compact,
    load_done,
    parse_widths,
    record_row,
    run_seed,
    run_sweep,
)

SMALL = {"n": 60, "f0": 1.0, "seed": 11}
WIDTHS = (0.5, 3.0)  # one clogs quickly, one drains quickly at g/F0 = 0.1


def small_spec(runs=4, **kw):
    return SweepSpec(g=(0.1,), w_over_d=WIDTHS, runs=runs, **{**SMALL, **kw})


def test_parse_widths():
    assert parse_widths("0.75:0.9:0.05") == [0.75, 0.8, 0.85, 0.9]
    assert parse_widths("0.8") == [0.8]
    assert parse_widths("1.75,1.9") == [1.75, 1.9]
    for bad in ["0.9:0.8:0.05", "0.8:0.9:0", "a,b", "0.8:0.9", "-1", "0.8,0.8"]:
        with pytest.raises(ParameterError):
            parse_widths(bad)


def test_run_seed_depends_on_identity_only():
    seeds = {run_seed(0, g, 1.0, w, r) for g in (0.1, 0.01) for w in (0.8, 0.85) for r in range(5)}
    assert len(seeds) == 20
    assert run_seed(0, 0.1, 1.0, 0.8, 3) == run_seed(0, 0.1, 1.0, 0.8, 3)
    assert run_seed(0, 0.1, 1.0, 0.8, 3) != run_seed(1, 0.1, 1.0, 0.8, 3)


@pytest.mark.slow
def test_two_worker_cluster_matches_one_worker(tmp_path):
    spec = small_spec()
    one = run_sweep(spec, tmp_path / "one", workers=1, progress=False)
    two = run_sweep(spec, tmp_path / "two", workers=2, progress=False)
    assert one.ok and two.ok and one.completed == two.completed == 8
    a = tables.read_table(tmp_path / "one" / "trials.csv", "trials")
    b = tables.read_table(tmp_path / "two" / "trials.csv", "trials")
    assert len(a) == 8
    assert sorted(zip(a["w_over_d"], a["run"])) == [(w, r) for w in WIDTHS for r in range(4)]
    assert set(a["outcome"]) <= {"clogged", "drained"}
    assert (
        a["seed"] == [run_seed(11, 0.1, 1.0, w, r) for w, r in zip(a["w_over_d"], a["run"])]
    ).all()
    pd.testing.assert_frame_equal(a, b)
    spec_json = json.loads((tmp_path / "one" / "sweep.json").read_text())
    assert spec_json["sweep"]["runs"] == 4 and spec_json["clogkit_version"]
    # Rerunning does nothing new.
    again = run_sweep(spec, tmp_path / "one", workers=1, progress=False)
    assert again.already_done == 8 and again.completed == 0


def test_changed_parameters_are_refused(tmp_path):
    run_sweep(small_spec(runs=2), tmp_path, workers=1, progress=False)
    before = (tmp_path / "trials.csv").read_bytes()
    with pytest.raises(ParameterError, match=r"other parameters \(n: 60 there, 80 now\)"):
        run_sweep(small_spec(runs=2, n=80), tmp_path, workers=1, progress=False)
    with pytest.raises(ParameterError, match=r"w_over_d: .* there"):
        run_sweep(
            SweepSpec(g=(0.1,), w_over_d=(0.5,), runs=2, **SMALL),
            tmp_path,
            workers=1,
            progress=False,
        )
    with pytest.raises(
        ParameterError, match=r"runs: 2 there, 1 now.*gain runs per point, not lose"
    ):
        run_sweep(small_spec(runs=1), tmp_path, workers=1, progress=False)
    assert (tmp_path / "trials.csv").read_bytes() == before


@pytest.mark.slow
def test_more_runs_extend_a_sweep_to_the_rows_of_a_fresh_one(tmp_path):
    first = run_sweep(
        small_spec(runs=2), tmp_path / "grown", workers=1, progress=False, command="sweep --runs 2"
    )
    with pytest.warns(ClogkitWarning, match="extending the sweep from 2 to 4 runs per point"):
        grown = run_sweep(
            small_spec(runs=4),
            tmp_path / "grown",
            workers=1,
            progress=False,
            command="sweep --runs 4",
        )
    assert first.completed == 4 and grown.already_done == 4 and grown.completed == 4
    run_sweep(small_spec(runs=4), tmp_path / "fresh", workers=1, progress=False)
    a = tables.read_table(tmp_path / "grown" / "trials.csv", "trials")
    b = tables.read_table(tmp_path / "fresh" / "trials.csv", "trials")
    pd.testing.assert_frame_equal(a, b)
    record = json.loads((tmp_path / "grown" / "sweep.json").read_text())
    assert record["sweep"]["runs"] == 4 and record["command"] == "sweep --runs 4"
    (step,) = record["extended"]
    assert step["from_runs"] == 2 and step["to_runs"] == 4
    assert step["previous_command"] == "sweep --runs 2"
    # the extended sweep is now the folder's sweep: rerunning it does nothing new
    again = run_sweep(small_spec(runs=4), tmp_path / "grown", workers=1, progress=False)
    assert again.already_done == 8 and again.completed == 0


def test_progress_lines_in_a_log_file(tmp_path, capsys, monkeypatch):
    # stderr captured by pytest is not a terminal: plain lines instead of a bar
    monkeypatch.setattr(progress_module, "LOG_EVERY_S", 0.0)
    run_sweep(small_spec(runs=1), tmp_path, workers=1)
    first = capsys.readouterr().err.splitlines()
    assert len(first) == 2
    assert re.fullmatch(
        r"sweep: 1/2 runs, clogged=[01], failed=0, [\d.]+ min elapsed, ~\d+ min left", first[0]
    )
    with pytest.warns(ClogkitWarning, match="extending"):
        run_sweep(small_spec(runs=2), tmp_path, workers=1)
    lines = capsys.readouterr().err.splitlines()
    assert [line.split(",")[0] for line in lines] == ["sweep: 3/4 runs", "sweep: 4/4 runs"]
    assert "left" not in lines[-1] and "failed=0" in lines[-1]
    # an explicit choice is kept: no lines when progress is off
    run_sweep(small_spec(runs=3), tmp_path / "quiet", workers=1, progress=False)
    assert capsys.readouterr().err == ""


def _sweep_cmd(out, runs, extra=()):
    return [
        sys.executable,
        "-m",
        "clogkit.cli.main",
        "sweep",
        "--g",
        "0.1",
        "--w-over-d",
        ",".join(map(str, WIDTHS)),
        "--runs",
        str(runs),
        "--n",
        "60",
        "--seed",
        "11",
        "--out",
        str(out),
        *extra,
    ]


def _rows(out):
    """Rows recorded so far (compacted table and results log); 0 before the first."""
    try:
        return len(load_done(out))
    except Exception:  # the folder is being created
        return 0


@pytest.mark.slow
def test_sigkill_then_resume_finishes_without_duplicates(tmp_path):
    out = tmp_path / "sweep"
    runs = 12
    total = runs * len(WIDTHS)
    table = out / "trials.csv"
    proc = subprocess.Popen(
        _sweep_cmd(out, runs, ["--workers", "1"]),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.monotonic() + 240
    while _rows(out) < 3 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    before = load_done(out)
    assert 3 <= len(before) < total, (
        "the sweep must be killed partway for this test to mean anything"
    )
    result = subprocess.run(
        _sweep_cmd(out, runs, ["--workers", "1"]), capture_output=True, text=True, timeout=300
    )
    assert result.returncode == 0, result.stderr
    after = pd.read_csv(table)
    assert len(after) == total
    assert not after.duplicated(["g_over_f0", "w_over_d", "run"]).any()
    merged = before.merge(after, on=["g_over_f0", "w_over_d", "run"], suffixes=("_b", "_a"))
    assert len(merged) == len(before)
    for column in ["seed", "outcome", "n_remaining", "t_end", "steps"]:
        assert (merged[f"{column}_b"] == merged[f"{column}_a"]).all(), column
    assert not (out / LOG_FILE).exists()  # folded into trials.csv
    leftovers = [p.name for p in out.iterdir() if "partial" in p.name]
    assert leftovers == []


def _scheduler_address(scheduler_file, timeout: float = 60.0) -> str:
    """The address a dask scheduler writes to its file, once the file is complete (it
    exists, empty, for a moment before its JSON is written)."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            return json.loads(scheduler_file.read_text())["address"]
        except (FileNotFoundError, json.JSONDecodeError, KeyError):
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


@pytest.mark.slow
def test_sweep_through_a_separate_dask_scheduler(tmp_path):
    scheduler_file = tmp_path / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    scheduler = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "distributed.cli.dask_scheduler",
            "--host",
            "127.0.0.1",
            "--port",
            "0",
            "--no-dashboard",
            "--scheduler-file",
            str(scheduler_file),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
        start_new_session=True,
    )
    worker = None
    try:
        address = _scheduler_address(scheduler_file)
        assert address.startswith("tcp://127.0.0.1:")
        worker = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_worker",
                address,
                "--nworkers",
                "1",
                "--nthreads",
                "1",
                "--no-dashboard",
                "--host",
                "127.0.0.1",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            env=env,
            start_new_session=True,
        )
        out = tmp_path / "sweep"
        result = subprocess.run(
            _sweep_cmd(out, 2, ["--scheduler", address]),
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert result.returncode == 0, result.stderr
        table = tables.read_table(Path(out) / "trials.csv", "trials")
        assert len(table) == 4 and set(table["outcome"]) <= {"clogged", "drained"}
    finally:
        for proc in (worker, scheduler):
            if proc is not None:
                os.killpg(proc.pid, signal.SIGTERM)
                proc.wait(timeout=30)


def test_results_log_survives_a_torn_line_and_compacts_into_trials_csv(tmp_path):
    spec = small_spec(runs=2)
    run_sweep(spec, tmp_path, workers=1, progress=False)
    full = load_done(tmp_path)
    assert not (tmp_path / LOG_FILE).exists() and len(full) == 4
    # Keep two rows in the table and two in the log, the last of them cut mid-line as a
    # kill during the append would leave it.
    tables.write_table(full.iloc[:2], tmp_path / "trials.csv", kind="trials")
    # the same run in table and log (a kill mid-compaction) is one run
    record_row(tmp_path, full.iloc[0].to_dict())
    for _, row in full.iloc[2:].iterrows():
        record_row(tmp_path, row.to_dict())
    raw = (tmp_path / LOG_FILE).read_bytes()
    (tmp_path / LOG_FILE).write_bytes(raw[: len(raw) - 40])
    seen = load_done(tmp_path)
    assert len(seen) == 3 and not seen.duplicated(["w_over_d", "run"]).any()
    # resuming reruns the torn run only, and leaves one compacted table
    again = run_sweep(spec, tmp_path, workers=1, progress=False)
    assert again.already_done == 3 and again.completed == 1
    assert not (tmp_path / LOG_FILE).exists()
    pd.testing.assert_frame_equal(tables.read_table(tmp_path / "trials.csv", "trials"), full)


def test_a_log_line_that_is_not_a_row_is_an_error_naming_the_file(tmp_path):
    (tmp_path / LOG_FILE).write_text('{"trial": 1}\nnot json\n{"a": 2}\n')
    with pytest.raises(Exception, match=r"trials.log.jsonl: line 2 is not a JSON trial row"):
        load_done(tmp_path)


def test_a_folder_from_before_the_log_is_read_and_resumed_without_rewriting_rows(tmp_path):
    # The committed g/F0 = 0.1 sweep (trials.csv only): read as it is, resuming it with
    # its own parameters has nothing to do and leaves its files byte for byte.
    source = Path(__file__).resolve().parents[1] / "results" / "paper_fig3c" / "g0.1"
    folder = tmp_path / "g0.1"
    folder.mkdir()
    for name in ("trials.csv", "trials.csv.meta.json", "sweep.json"):
        (folder / name).write_bytes((source / name).read_bytes())
    spec = SweepSpec.from_dict(json.loads((folder / "sweep.json").read_text())["sweep"])
    assert len(load_done(folder)) == 700
    report = run_sweep(spec, folder, workers=1, progress=False)
    assert report.already_done == 700 and report.completed == 0
    for name in ("trials.csv", "trials.csv.meta.json", "sweep.json"):
        assert (folder / name).read_bytes() == (source / name).read_bytes(), name
    # An old-layout sweep cut short resumes: the rows it had keep their lines.
    small = tmp_path / "old"
    run_sweep(small_spec(runs=2), small, workers=1, progress=False)
    lines = (small / "trials.csv").read_text().splitlines()
    (small / "trials.csv").write_text("\n".join(lines[:3]) + "\n")
    run_sweep(small_spec(runs=2), small, workers=1, progress=False)
    assert (small / "trials.csv").read_text().splitlines() == lines


def test_compact_without_a_log_leaves_the_table_alone(tmp_path):
    run_sweep(small_spec(runs=1), tmp_path, workers=1, progress=False)
    before = (tmp_path / "trials.csv").read_bytes()
    rows = compact(tmp_path, small_spec(runs=1))
    assert len(rows) == 2 and (tmp_path / "trials.csv").read_bytes() == before


def _start(args, env):
    return subprocess.Popen(
        [sys.executable, "-m", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=env,
        start_new_session=True,
    )


@pytest.mark.slow
def test_a_killed_dask_worker_loses_and_doubles_no_run(tmp_path):
    # A scheduler and two `dask worker` processes; one worker is SIGKILLed (with its
    # nanny) once the sweep has recorded a few runs. The scheduler reruns what the dead
    # worker held on the other; the sweep must end with every run exactly once.
    scheduler_file = tmp_path / "scheduler.json"
    env = {**os.environ, "DASK_DISTRIBUTED__WORKER__DAEMON": "False"}
    procs = [
        _start(
            [
                "distributed.cli.dask_scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                "0",
                "--no-dashboard",
                "--scheduler-file",
                str(scheduler_file),
            ],
            env,
        )
    ]
    try:
        address = _scheduler_address(scheduler_file)
        worker_args = [
            "distributed.cli.dask_worker",
            address,
            "--nworkers",
            "1",
            "--nthreads",
            "1",
            "--no-dashboard",
            "--host",
            "127.0.0.1",
        ]
        workers = [_start(worker_args, env), _start(worker_args, env)]
        procs += workers
        out = tmp_path / "sweep"
        runs = 8
        sweep = subprocess.Popen(
            _sweep_cmd(out, runs, ["--scheduler", address]),
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        procs.append(sweep)
        deadline = time.monotonic() + 240
        while _rows(out) < 3 and sweep.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert sweep.poll() is None, "the sweep must still be running when a worker dies"
        os.killpg(workers[0].pid, signal.SIGKILL)
        workers[0].wait()
        _, err = sweep.communicate(timeout=300)
        assert sweep.returncode == 0, err
        table = tables.read_table(out / "trials.csv", "trials")
        expected = sorted((w, r) for w in WIDTHS for r in range(runs))
        assert sorted(zip(table["w_over_d"], table["run"])) == expected
        assert not (out / LOG_FILE).exists()
        assert "0 failed" in err
    finally:
        for proc in reversed(procs):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGTERM)
                proc.wait(timeout=30)


def test_sweep_rows_carry_relaxed_and_pclog_warns_about_unconverged_runs(tmp_path, capsys):
    from clogkit.cli.main import main

    run_sweep(small_spec(runs=1), tmp_path / "s", workers=1, progress=False)
    assert load_done(tmp_path / "s")["relaxed"].eq(True).all()
    source = Path(__file__).resolve().parents[1] / "results" / "paper_fig3c" / "g0.1"
    trials = tables.read_table(source / "trials.csv", "trials")
    path = tmp_path / "trials.csv"
    tables.write_table(trials.assign(relaxed=True), path, kind="trials")
    assert main(["pclog", str(path), "--n-boot", "50"]) == 0
    assert "warning" not in capsys.readouterr().err
    trials["relaxed"] = [i % 100 != 7 for i in range(len(trials))]  # 7 unconverged starts
    unfinished = trials.index[:3]
    trials.loc[unfinished, "outcome"] = "unfinished"
    trials["clogged"] = trials["clogged"].astype(object)
    trials.loc[unfinished, ["clogged", "arch_size"]] = None
    tables.write_table(trials, path, kind="trials")
    assert main(["pclog", str(path), "--n-boot", "50"]) == 0
    warned = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert len(warned) == 1
    assert "3 unfinished" in warned[0] and "7 whose start did not converge" in warned[0]


def test_parameters_the_simulator_refuses_are_refused_before_the_sweep_starts(tmp_path):
    with pytest.raises(ParameterError, match="stability bound"):
        run_sweep(small_spec(sim={"dt": 100.0}), tmp_path / "s", workers=1, progress=False)
    assert not (tmp_path / "s").exists()
