"""corrections.csv: written by ``clogkit review``, applied by pclog, kept by analyze."""

from __future__ import annotations

import json
import shutil

import pandas as pd
import pytest

from clogkit import tables
from clogkit.cli.main import main
from clogkit.corrections import (
    CORRECTIONS_FILE,
    add_corrections,
    apply_corrections,
    read_corrections,
    read_trials,
)
from clogkit.errors import InputError


def _trials(folder, clogged=4, drained=6, ambiguous=1, w_over_d=1.5):
    """A trials.csv of one condition: ``clogged`` + ``drained`` finished trials and
    ``ambiguous`` unfinished ones (ids c0.., d0.., a0..)."""
    rows = []
    for prefix, outcome, n in (("c", "clogged", clogged), ("d", "drained", drained)):
        rows += [{"trial": f"{prefix}{k}", "outcome": outcome} for k in range(n)]
    rows += [{"trial": f"a{k}", "outcome": "ambiguous"} for k in range(ambiguous)]
    for row in rows:
        row.update(
            source="synthetic",
            kind="experiment",
            material="hydrogel",
            n_initial=120,
            n_remaining=40 if row["outcome"] != "drained" else 0,
            clogged={"clogged": True, "drained": False}.get(row["outcome"]),
            arch_size={"clogged": 3, "drained": 0}.get(row["outcome"]),
            t_end=4.0,
            d=16.0,
            d_std=1.0,
            w=16.0 * w_over_d,
            w_over_d=w_over_d,
            hopper_angle_deg=34.0,
            length_unit="px",
        )
    folder.mkdir(parents=True, exist_ok=True)
    return tables.write_table(pd.DataFrame(rows), folder / "trials.csv", kind="trials")


def _figure_provenance(png):
    """The provenance clogkit stores in a PNG's Description text chunk."""
    from PIL import Image

    with Image.open(png) as image:
        return json.loads(image.text["Description"])["parameters"]


def _pclog(folder, out, capsys):
    assert main(["pclog", str(folder / "trials.csv"), "--bins", "exact", "--out", str(out)]) in (
        0,
        2,  # a single w/d cannot be fitted; the P_clog table is still written
    )
    text = capsys.readouterr().out
    return tables.read_table(out / "pclog.csv"), text


def test_one_corrected_trial_changes_the_pclog_table(tmp_path, capsys):
    folder = tmp_path / "analysis"
    _trials(folder)
    before, text = _pclog(folder, tmp_path / "before", capsys)
    assert (before["n_trials"].item(), before["n_clogged"].item()) == (10, 4)
    assert "correction" not in text

    assert (
        main(
            [
                "review",
                str(folder),
                "--trial",
                "c0",
                "--set",
                "outcome=drained",
                "--reason",
                "the arch breaks in the last frames",
                "--who",
                "tester",
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "c0: outcome clogged -> drained" in out and "1 trial row(s) changed" in out
    after, text = _pclog(folder, tmp_path / "after", capsys)
    assert (after["n_trials"].item(), after["n_clogged"].item()) == (10, 3)
    assert after["p_clog"].item() == pytest.approx(0.3)
    assert "1 correction(s) applied, 1 trial row(s) changed" in text
    record = tables.read_provenance(tmp_path / "after" / "pclog.csv")["parameters"]
    (applied,) = record["corrections"]
    assert applied["rows_changed"] == 1
    assert applied["changed"]["c0"]["outcome"] == ["clogged", "drained"]
    assert _figure_provenance(tmp_path / "after" / "pclog.png")["corrections"] == [applied]

    # an ambiguous trial judged clogged by eye now counts: 11 trials, 4 clogged
    add_corrections(folder, "a0", {"outcome": "clogged", "arch_size": "2"}, reason="by eye")
    again, _ = _pclog(folder, tmp_path / "again", capsys)
    assert (again["n_trials"].item(), again["n_clogged"].item()) == (11, 4)
    fixes = read_corrections(folder / CORRECTIONS_FILE)
    assert list(fixes["trial"]) == ["c0", "a0", "a0"]
    assert list(fixes["who"][:1]) == ["tester"] and fixes["when"].str.len().min() > 0


def test_a_later_row_supersedes_and_a_correction_back_changes_nothing(tmp_path):
    folder = tmp_path / "a"
    _trials(folder)
    add_corrections(folder, "c1", {"outcome": "drained"}, reason="first look")
    _, report = add_corrections(folder, "c1", {"outcome": "clogged"}, reason="second look")
    assert report.n_corrections == 2 and report.rows_changed == 0
    trials, report = read_trials(folder)
    assert trials.set_index("trial").loc["c1", "outcome"] == "clogged"
    assert bool(trials.set_index("trial").loc["c1", "clogged"]) is True


def test_derived_columns_follow():
    trials = pd.DataFrame(
        {
            "trial": ["x"],
            "outcome": ["clogged"],
            "clogged": [True],
            "arch_size": [3],
            "w": [24.0],
            "d": [16.0],
            "w_over_d": [1.5],
        }
    )
    fix = pd.DataFrame(
        [["x", "w", "32", "exit corner mis-fitted", "", ""]],
        columns=["trial", "field", "value", "reason", "who", "when"],
    )
    fixed, report = apply_corrections(trials, fix)
    assert fixed["w_over_d"].item() == pytest.approx(2.0)
    assert set(report.changed["x"]) == {"w", "w_over_d"}


@pytest.mark.parametrize(
    "setting, message",
    [
        (("--trial", "nope", "--set", "outcome=drained"), "trial 'nope' is not in the trials"),
        (("--trial", "c0", "--set", "colour=red"), "field 'colour' is not a column"),
        (("--trial", "c0", "--set", "clogged=false"), "cannot be corrected (it follows outcome)"),
        (("--trial", "c0", "--set", "outcome=stuck"), "is not one of drained, clogged"),
        (("--trial", "c0", "--set", "arch_size=-1"), "cannot be negative"),
        (("--trial", "c0", "--set", "w_over_d=0"), "must be positive"),
        (("--trial", "c0", "--set", "n_initial=many"), "is not a number"),
        (("--trial", "c0", "--set", "outcome"), "--set needs FIELD=VALUE"),
        (("--trial", "c0", "--set", "n_remaining=121"), "n_remaining = 121 exceeds n_initial"),
        (("--trial", "d0", "--set", "outcome=clogged"), "a clog holds particles"),
    ],
)
def test_a_bad_correction_is_one_line_exit_2_and_writes_nothing(
    tmp_path, capsys, setting, message
):
    folder = tmp_path / "a"
    _trials(folder)
    status = main(["review", str(folder), *setting, "--reason", "x"])
    err = capsys.readouterr().err
    assert status == 2
    assert len(err.strip().splitlines()) == 1 and message in err
    assert not (folder / CORRECTIONS_FILE).exists()


def test_a_bad_hand_edit_names_the_file_and_line_for_every_reader(tmp_path, capsys):
    folder = tmp_path / "a"
    _trials(folder)
    add_corrections(folder, "c0", {"outcome": "drained"}, reason="ok")
    with open(folder / CORRECTIONS_FILE, "a") as handle:
        handle.write("ghost,outcome,drained,typo in the id,me,today\n")
    for args in (
        ["pclog", str(folder / "trials.csv"), "--out", str(tmp_path / "o")],
        ["review", str(folder)],
    ):
        assert main(args) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1
        assert f"{CORRECTIONS_FILE} line 3: trial 'ghost'" in err
    assert not (tmp_path / "o").exists()
    with pytest.raises(InputError, match="has no reason"):
        apply_corrections(
            tables.read_table(folder / "trials.csv"),
            pd.DataFrame(
                [["c0", "outcome", "drained", "", "", ""]],
                columns=list(read_corrections(folder / CORRECTIONS_FILE).columns),
            ),
        )


@pytest.mark.slow
def test_a_rerun_of_analyze_keeps_the_corrections(tmp_path, capsys):
    import clogkit as ck

    out = tmp_path / "analysis"
    video = ck.data.video_path("emulsion_clogged")
    # the last 30 frames (the clog forms at frame 44): corrections do not need the rest
    analyze = ["analyze", str(video), "--frames", "30:60", "--out", str(out)]
    assert main(analyze) == 0
    (trial,) = tables.read_table(out / "trials.csv")["trial"]
    assert (
        main(
            [
                "review",
                str(out),
                "--trial",
                trial,
                "--set",
                "outcome=ambiguous",
                "--reason",
                "the arch is hidden by a bubble",
            ]
        )
        == 0
    )
    kept = (out / CORRECTIONS_FILE).read_bytes()
    capsys.readouterr()
    assert main(analyze) == 0
    assert (out / CORRECTIONS_FILE).read_bytes() == kept
    raw = tables.read_table(out / "trials.csv")
    assert raw["outcome"].item() == "clogged"  # trials.csv is the analysis' own
    corrected, report = read_trials(out)
    assert corrected["outcome"].item() == "ambiguous" and report.rows_changed == 1
    assert json.loads(json.dumps(report.record()))["changed"][trial]["clogged"] == [True, None]


def test_corrections_are_per_trials_csv_only(tmp_path):
    folder = tmp_path / "a"
    path = _trials(folder)
    add_corrections(folder, "c0", {"outcome": "drained"}, reason="x")
    shutil.copy(path, folder / "other_trials.csv")
    assert read_trials(folder / "other_trials.csv")[1].path is None
    assert read_trials(folder)[1].rows_changed == 1


def _sim_trials(folder):
    """Bubble-model trials of one g/F0 at five w/d, clogging less as w/d grows."""
    rows = []
    for w, n_clog in ((1.4, 9), (1.6, 7), (1.8, 4), (2.0, 2), (2.2, 1)):
        for k in range(10):
            outcome = "clogged" if k < n_clog else "drained"
            rows.append(
                {
                    "trial": f"w{w}-r{k}",
                    "source": "bubble-model",
                    "kind": "simulation",
                    "material": "bubble-model",
                    "outcome": outcome,
                    "n_initial": 200,
                    "n_remaining": 50 if outcome == "clogged" else 0,
                    "clogged": outcome == "clogged",
                    "arch_size": 3 if outcome == "clogged" else 0,
                    "t_end": 100.0,
                    "d": 2.0,
                    "d_std": 0.2,
                    "w": 2.0 * w,
                    "w_over_d": w,
                    "hopper_angle_deg": 34.0,
                    "length_unit": "R",
                    "g_over_f0": 0.01,
                    "f0": 1.0,
                }
            )
    folder.mkdir(parents=True, exist_ok=True)
    return tables.write_table(pd.DataFrame(rows), folder / "trials.csv", kind="trials")


def test_collapse_applies_corrections_and_flags_stale_fits(tmp_path, capsys):
    folder = tmp_path / "sweep"
    _sim_trials(folder)
    common = ["--n-boot", "50"]
    assert (
        main(
            [
                "collapse",
                "--simulations",
                str(folder),
                "--out",
                str(tmp_path / "a.png"),
                "--table",
                str(tmp_path / "a.csv"),
                *common,
            ]
        )
        == 0
    )
    before = tables.read_table(tmp_path / "a.csv")["a"].item()
    assert (
        main(
            [
                "pclog",
                str(folder / "trials.csv"),
                "--by",
                "g_over_f0",
                "--out",
                str(tmp_path / "fits"),
                *common,
            ]
        )
        == 0
    )
    for k in range(7, 10):  # three drained runs at w/d = 2.2 judged clogged
        add_corrections(
            folder, f"w2.2-r{k}", {"outcome": "clogged", "n_remaining": "40"}, reason="arch"
        )
    capsys.readouterr()
    assert (
        main(
            [
                "collapse",
                "--simulations",
                str(folder),
                "--out",
                str(tmp_path / "b.png"),
                "--table",
                str(tmp_path / "b.csv"),
                *common,
            ]
        )
        == 0
    )
    out = capsys.readouterr().out
    assert "6 correction(s) applied, 3 trial row(s) changed" in out  # 2 fields x 3
    after = tables.read_table(tmp_path / "b.csv")["a"].item()
    assert after > before  # more clogs at the widest exit move the centre out
    (record,) = tables.read_provenance(tmp_path / "b.csv")["parameters"]["corrections"]
    assert record["rows_changed"] == 3
    assert _figure_provenance(tmp_path / "b.png")["corrections"] == [record]
    # fits made before the corrections: collapse says they are stale
    fits = tmp_path / "fits" / "fits.csv"
    assert (
        main(["collapse", "--simulations", str(fits), "--out", str(tmp_path / "c.png"), *common])
        == 0
    )
    err = capsys.readouterr().err
    assert "clogkit: note: " in err and "was written after it; rerun clogkit pclog" in err
