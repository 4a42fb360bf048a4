"""-q/--quiet and -v/--verbose on every command, through logging; simulate's log lines."""

from __future__ import annotations

import logging
import shutil

import numpy as np
import pytest

import clogkit as ck
import clogkit.progress as progress_module
from clogkit.cli import main as cli_main
from clogkit.cli.main import main


@pytest.fixture
def folder_with_a_note(tmp_path):
    """A video with a single image beside it: ``clogkit info`` notes the image ignored."""
    shutil.copy(ck.data.video_path("emulsion_drained"), tmp_path / "trial.mp4")
    from clogkit.io.video import write_image

    write_image(tmp_path / "stray.png", np.zeros((8, 8), dtype=np.uint8))
    return tmp_path


def test_notes_print_by_default_and_quiet_silences_them(folder_with_a_note, capsys):
    assert main(["info", str(folder_with_a_note)]) == 0
    out, err = capsys.readouterr()
    assert "trial.mp4" in out
    assert err.startswith("clogkit: note: ") and "stray.png" in err
    for args in (["-q", "info"], ["info", "-q"], ["info", "--quiet"]):
        assert main([*args, str(folder_with_a_note)]) == 0
        out, err = capsys.readouterr()
        assert "trial.mp4" in out and err == ""  # results stay, the note goes


def test_quiet_still_prints_errors(tmp_path, capsys):
    assert main(["-q", "info", str(tmp_path / "missing.mp4")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("clogkit: error: ")


def test_verbose_adds_a_time_per_stage(tmp_path, capsys):
    trials = tmp_path / "t.csv"
    # the paper's Table I as counts: one quick ls fit
    shutil.copy(ck.data.sample_dir() / "paper_table1_emulsion_pclog.csv", trials)
    args = ["pclog", str(trials), "--n-boot", "50", "--out", str(tmp_path / "o")]
    assert main(args) == 0
    assert "time:" not in capsys.readouterr().err
    assert main(["-v", *args]) == 0
    err = capsys.readouterr().err.splitlines()
    stages = [line.split("time: ", 1)[1] for line in err if line.startswith("clogkit: time: ")]
    names = [s.rsplit(" ", 2)[0] for s in stages]
    assert names == [
        "pclog: read inputs and corrections",
        "pclog: ls fits",
        "clogkit pclog (whole command)",
    ]
    assert all(float(s.rsplit(" ", 2)[1]) >= 0 for s in stages)


def test_quiet_and_verbose_together_is_a_usage_error(capsys):
    assert main(["-q", "info", "-v", "x"]) == 2
    assert "cannot be used together" in capsys.readouterr().err


def test_every_command_takes_both_flags():
    import click

    def walk(command, path):
        names = {p.name for p in command.params}
        assert {"quiet", "verbose"} <= names, path
        if isinstance(command, click.Group):
            for sub_name, sub in command.commands.items():
                walk(sub, f"{path} {sub_name}")

    group = cli_main.cli
    ctx = click.Context(group)
    for name in group.list_commands(ctx):
        walk(group.get_command(ctx, name), name)


def test_main_leaves_the_callers_logger_as_it_was(folder_with_a_note, capsys):
    logger = logging.getLogger("clogkit")
    before = (logger.level, list(logger.handlers), logger.propagate)
    main(["-q", "info", str(folder_with_a_note)])
    capsys.readouterr()
    assert (logger.level, list(logger.handlers), logger.propagate) == before
    assert not progress_module.quiet()


def test_a_long_simulate_run_writes_progress_lines_to_a_log_file(monkeypatch, capsys):
    monkeypatch.setattr(progress_module, "LOG_EVERY_S", 0.0)  # a line per chunk of steps
    args = ["simulate", "--g", "0.1", "--w-over-d", "1.0", "--n", "60", "--seed", "2"]
    assert main(args) == 0
    out, err = capsys.readouterr()  # stderr is captured: not a terminal, as a log file
    lines = [line for line in err.splitlines() if line.startswith("simulate: ")]
    assert len(lines) >= 2
    left = [int(line.split("left=")[1].split(",")[0]) for line in lines]
    times = [float(line.split("t=")[1].split(",")[0]) for line in lines]
    assert left == sorted(left, reverse=True) and times == sorted(times)
    assert all("min left" not in line for line in lines)  # a run may clog: no estimate
    remaining = int(out.split(" of 60 droplets")[0].rsplit(" ", 1)[1])
    assert left[-1] == remaining  # the last line is the end state
    assert main(["-q", *args]) == 0
    assert "simulate: " not in capsys.readouterr().err
