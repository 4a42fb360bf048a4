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


def test_library_messages_name_parameters_and_the_cli_shows_flags(tmp_path, capsys):
    from clogkit.analysis.survival import per_particle_table
    from clogkit.errors import ParameterError
    from clogkit.report import write_report
    from clogkit.vision.analyze import parse_scale
    from clogkit.vision.detect import parse_diameter, parse_roi

    # the library names its own parameters, never a flag
    for call, name in (
        (lambda: parse_scale("5"), "scale"),
        (lambda: parse_roi("1,2"), "roi"),
        (lambda: parse_diameter("abc"), "diameter"),
        (lambda: parse_diameter("-3"), "diameter"),
        (lambda: parse_diameter("20-"), "diameter"),
        (lambda: parse_diameter("inf"), "diameter"),
        (lambda: write_report(tmp_path, top=-1), "top"),
        (lambda: per_particle_table(None, at_n=[0]), "at_n"),
    ):
        with pytest.raises(ParameterError, match=f"^{name} ") as caught:
            call()
        assert "--" not in str(caught.value)
    # the CLI shows the leading parameter as the invoked command's flag, and only then
    detect = cli_main.cli.get_command(None, "detect")
    assert cli_main.as_flag("roi must be x0,y0,x1,y1", detect) == "--roi must be x0,y0,x1,y1"
    assert cli_main.as_flag("top must be >= 0", detect) == "top must be >= 0"
    assert cli_main.as_flag("roughly 3 roi", detect) == "roughly 3 roi"
    assert cli_main.main(["report", str(tmp_path), "--top", "-1"]) == 2
    assert capsys.readouterr().err.strip() == "clogkit: error: --top must be >= 0, got -1"


def test_keyword_form_of_a_parameter_is_shown_as_the_flag(tmp_path, capsys):
    """``by=COL`` (pclog), ``sample_dir=PATH`` (demo), a leading ``frames`` (analyze)."""
    import pandas as pd

    from clogkit.analysis.pclog import pclog_fits
    from clogkit.config import parse_frames
    from clogkit.errors import ParameterError

    with pytest.raises(ParameterError, match=r"^frames must be START:STOP"):
        parse_frames("7")
    demo = cli_main.cli.get_command(None, "demo")
    shown = cli_main.as_flag("no sample data; or pass sample_dir=PATH", demo)
    assert shown == "no sample data; or pass --sample-data PATH"
    analyze = cli_main.cli.get_command(None, "analyze")
    assert cli_main.as_flag("frames must be START:STOP", analyze).startswith("--frames must")
    sweep = cli_main.cli.get_command(None, "sweep")
    shown = cli_main.as_flag("rerun with dt=0.1 or use a new folder (out_dir=DIR)", sweep)
    assert shown == "rerun with --dt 0.1 or use a new folder (--out DIR)"
    assert "(--w-over-d A:B:C)" in cli_main.as_flag("extend it (w_over_d=A:B:C)", sweep)
    # only listed parameters, only where the command has them
    assert cli_main.as_flag("run=3 seed=4: failed", demo) == "run=3 seed=4: failed"
    trials = tmp_path / "trials.csv"
    rows = [
        {"w_over_d": w, "clogged": w < 1.0, "material": m}
        for w in (0.8, 0.9, 1.0, 1.1, 1.2)
        for m in ("emulsion", "hydrogel")
    ]
    pd.DataFrame(rows).to_csv(trials, index=False)
    with pytest.raises(ParameterError, match=r"\(by=material\)"):
        pclog_fits(pd.read_csv(trials))
    assert cli_main.main(["pclog", str(trials), "--out", str(tmp_path / "out")]) == 2
    assert "(--by material)" in capsys.readouterr().err


def test_auto_look_states_its_own_lower_limit_of_a_diameter_hint():
    """A single diameter d is searched from d/1.5 to 1.5 d: d = 3 passes the parser
    (> 2 px) but not the auto look, whose message says why (it once said "must be > 2 px,
    got 3.0")."""
    import numpy as np

    from clogkit.errors import ParameterError
    from clogkit.vision.detect import locate

    img = np.random.default_rng(0).normal(0.5, 0.1, (64, 64)).astype(np.float32)
    with pytest.raises(ParameterError, match=r"^diameter must be > 3 px for the auto look"):
        locate(img, diameter=3.0)
    with pytest.raises(ParameterError, match=r"^diameter must be a range MIN-MAX"):
        locate(img, diameter=(1.0, 8.0))
