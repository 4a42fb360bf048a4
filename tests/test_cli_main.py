"""The clogkit entry point: version, help, and one-line user errors."""

import subprocess
import sys

import click
import pytest

from clogkit import __version__
from clogkit.cli import main as cli_main
from clogkit.errors import InputError


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "clogkit.cli.main", *args],
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_version():
    result = run("--version")
    assert result.returncode == 0
    assert __version__ in result.stdout


def test_help_lists_every_registered_command():
    result = run("--help")
    assert result.returncode == 0
    for name in cli_main.SUBCOMMANDS:
        assert name.replace("_", "-") in result.stdout


def test_unknown_command_is_one_line_exit_2():
    result = run("frobnicate")
    assert result.returncode == 2
    assert len(result.stderr.strip().splitlines()) == 1
    assert "frobnicate" in result.stderr


def test_user_error_is_one_line_and_debug_shows_traceback(monkeypatch, capsys):
    @click.command(name="boom")
    def boom():
        raise InputError("trial.avi", "not a video")

    monkeypatch.setattr(cli_main, "SUBCOMMANDS", [*cli_main.SUBCOMMANDS, "boom"])
    monkeypatch.setattr(
        cli_main._LazyGroup,
        "get_command",
        lambda self, ctx, name: boom if name == "boom" else None,
    )
    assert cli_main.main(["boom"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == "clogkit: error: trial.avi: not a video"
    with pytest.raises(InputError):
        cli_main.main(["--debug", "boom"])
