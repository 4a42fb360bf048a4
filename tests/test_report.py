"""``clogkit report``: one self-contained HTML page, checked in a real headless browser."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import clogkit as ck
from clogkit import tables
from clogkit.cli.main import main
from clogkit.corrections import add_corrections
from clogkit.report import arch_tolerance_needed, doubt_scores, write_report

ROOT = Path(__file__).resolve().parents[1]
SWEEP = ROOT / "results" / "paper_fig3c" / "g0.01"
#: The analysis folder of the demo as .ci/run writes it (clogkit demo --out .ci/demo_output).
DEMO_VIDEOS = ROOT / ".ci" / "demo_output" / "videos"
#: Chromium flags for a headless run that talks to no network service.
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
)


def _chromium() -> str | None:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


def _browse(html: Path, tmp: Path, *args: str, timeout: float = 120.0):
    browser = _chromium()
    if browser is None:
        pytest.skip("no chromium on PATH (apt-get install chromium; .ci/run installs it)")
    profile = tmp / f"profile-{len(list(tmp.glob('profile-*')))}"
    return subprocess.run(
        [
            browser,
            *CHROMIUM_FLAGS,
            f"--user-data-dir={profile}",
            "--virtual-time-budget=10000",
            *args,
            html.resolve().as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=True,
    )


@pytest.fixture(scope="module")
def analysis(tmp_path_factory):
    """A real analysis folder: the sample video of one chamber filmed over three trials
    (clogged, clogged, drained)."""
    out = tmp_path_factory.mktemp("analysis")
    video = ck.data.video_path("hydrogel_chamber_three_trials")
    status = main(["-q", "analyze", str(video), "--out", str(out)])
    assert status == 0
    return out


@pytest.fixture
def sweep(tmp_path):
    if not (SWEEP / "trials.csv").is_file():
        pytest.skip(f"{SWEEP} is not in this checkout")
    for name in ("trials.csv", "trials.csv.meta.json", "sweep.json"):
        shutil.copy(SWEEP / name, tmp_path / name)
    return tmp_path


def _rows(page: str) -> list[str]:
    body = page.split('id="trials-table"', 1)[1].split("<tbody>", 1)[1].split("</tbody>", 1)[0]
    return re.findall(r'<tr id="[^"]+" data-trial="([^"]+)"', body)


@pytest.mark.xdist_group("report_analysis")
def test_block_wall_trials_carry_the_exit_widths_standard_error(analysis):
    """The renderer's block walls (the corner search) give each trial row a finite
    ``w_err`` (px): the statistical error of the two line fits at each corner (NaN
    before session 19), a small fraction of a pixel on this clean sample video."""
    trials = tables.read_table(analysis / "trials.csv")
    assert (trials["geometry"] == "auto").all()
    w_err = trials["w_err"].astype(float)
    assert np.isfinite(w_err).all() and (w_err > 0).all() and (w_err < 0.5).all()


@pytest.mark.xdist_group("report_analysis")
def test_analysis_report_is_self_contained_and_applies_corrections(analysis, tmp_path, capsys):
    trials = tables.read_table(analysis / "trials.csv")
    assert list(trials["outcome"]) == ["clogged", "clogged", "drained"]
    target = "hydrogel_chamber_three_trials#3"
    add_corrections(analysis, target, {"outcome": "ambiguous"}, reason="refill starts early")
    out = tmp_path / "r.html"
    try:
        assert main(["report", str(analysis), "--out", str(out)]) == 0
    finally:
        (analysis / "corrections.csv").unlink()
    text = capsys.readouterr().out
    assert "1 correction(s) applied, 1 trial row(s) changed" in text
    # the outcome's doubt (1) plus the small one of the trial's w/d standard error
    assert re.search(rf"review {re.escape(target)} \(doubt 1\.\d\d\): outcome ambiguous", text)
    page = out.read_text()
    assert _rows(page) == list(trials["trial"])
    assert page.count('class="thumb"') == 3 and page.count('class="viewer"') == 3
    assert page.count('class="text corrected"') == 1  # the outcome cell (clogged is not shown)
    assert 'id="corrections-table"' in page and "refill starts early" in page
    # nothing to fetch: every image inline, no URL of any scheme but data:
    sources = re.findall(r'(?:src|href)="([^"#][^"]*)"', page)
    assert sources and all(s.startswith("data:image/") for s in sources)
    meta = json.loads(
        page.split('<script type="application/json" id="provenance">')[1].split("</script>")[0]
    )
    assert meta["parameters"]["corrections"]["rows_changed"] == 1
    assert meta["clogkit_version"] == ck.__version__


def test_sweep_report_has_a_row_per_run_and_the_fit(sweep, capsys):
    assert main(["report", str(sweep)]) == 0
    text = capsys.readouterr().out
    assert "350 trial(s) (sweep), 0 overlay(s)" in text
    assert re.search(r"P_clog all trials: a = 1\.8\d* \[", text)
    page = (sweep / "report.html").read_text()
    assert len(_rows(page)) == 350
    assert 'class="figure"' in page and 'class="thumb"' not in page


@pytest.mark.xdist_group("report_analysis")
def test_browser_shows_every_row_and_decodes_every_thumbnail(analysis, sweep, tmp_path):
    report = write_report(analysis, tmp_path / "analysis.html")
    dom = _browse(report.path, tmp_path, "--dump-dom").stdout
    check = json.loads(re.search(r'<pre id="image-check"[^>]*>(.*?)</pre>', dom, re.S)[1])
    assert check["rows"] == 3 and check["thumbnails"] == 3
    assert check["decoded"] == 3 and set(check["widths"]) == {160}
    assert check["figure_width"] > 0
    shot = tmp_path / "report.png"
    _browse(report.path, tmp_path, f"--screenshot={shot}", "--window-size=1200,900")
    import cv2

    image = cv2.imread(str(shot))
    assert image.shape[:2] == (900, 1200) and image.std() > 10  # a page, not a blank

    sweep_page = write_report(sweep, tmp_path / "sweep.html")
    dom = _browse(sweep_page.path, tmp_path, "--dump-dom").stdout
    check = json.loads(re.search(r'<pre id="image-check"[^>]*>(.*?)</pre>', dom, re.S)[1])
    assert check["rows"] == 350 and check["thumbnails"] == 0 and check["figure_width"] > 0


def test_browser_on_the_demo_analysis_folder(tmp_path):
    if not (DEMO_VIDEOS / "trials.csv").is_file():
        pytest.skip(f"no demo output at {DEMO_VIDEOS} (.ci/run writes it before the tests)")
    report = write_report(DEMO_VIDEOS, tmp_path / "demo.html")
    n = len(tables.read_table(DEMO_VIDEOS / "trials.csv"))
    dom = _browse(report.path, tmp_path, "--dump-dom").stdout
    check = json.loads(re.search(r'<pre id="image-check"[^>]*>(.*?)</pre>', dom, re.S)[1])
    assert check["rows"] == n == report.n_trials
    assert check["thumbnails"] == check["decoded"] == report.n_thumbnails == n
    _browse(report.path, tmp_path, f"--screenshot={tmp_path / 'demo.png'}")
    assert (tmp_path / "demo.png").stat().st_size > 10_000


def _one_particle_arch(folder: Path, radius: float) -> Path:
    """A trial folder whose last frame holds one particle in the exit of a 20 px hopper,
    its centre 10 px from both corners."""
    trial = folder / "video" / "trial_01"
    trial.mkdir(parents=True)
    tracks = pd.DataFrame(
        {
            "frame": [0, 1],
            "x": [100.0, 100.0],
            "y": [60.0, 100.0],
            "r": [radius, radius],
            "particle": [0, 0],
            "vx": [np.nan, 0.0],
            "vy": [np.nan, 0.0],
        }
    )
    hopper = {
        "exit_width_px": 20.0,
        "left_angle_deg": 34.0,
        "right_angle_deg": 34.0,
        "exit_x_px": 100.0,
        "exit_y_px": 100.0,
        "flow": "down",
    }
    tables.write_table(
        tracks, trial / "tracks.parquet", kind="tracks", parameters={"hopper": hopper}
    )
    return trial


@pytest.mark.parametrize(
    "gap, expected",
    [(1.09, 0.6), (1.01, 1 / 15), (1.20, None)],  # gap = corner distance / radius
)
def test_arch_tolerance_needed_against_geometry(tmp_path, gap, expected):
    from clogkit.vision.trial import ARCH_CONTACT_TOLERANCE

    trial = _one_particle_arch(tmp_path, 10.0 / gap)
    fraction = arch_tolerance_needed(trial)
    if expected is None:  # beyond the tolerance: no arch at all
        assert np.isnan(fraction)
    else:  # touches both corners once the slack reaches gap - 1
        assert fraction == pytest.approx((gap - 1) / ARCH_CONTACT_TOLERANCE, abs=1 / 128)
        assert fraction == pytest.approx(expected, abs=1 / 128)


def test_doubt_parts():
    trials = pd.DataFrame(
        {
            "trial": ["ok", "amb", "unf", "noarch", "werr", "few"],
            "kind": "experiment",
            "outcome": ["clogged", "ambiguous", "unfinished", "clogged", "drained", "drained"],
            "arch_size": [3, None, None, None, 0, 0],
            "n_initial": [100, 100, 100, 100, 100, 25],
            "w": [30.0] * 6,
            "w_over_d": [1.5] * 6,
            "w_err": [0.2, 0.0, 0.0, 0.0, 1.0, 0.0],
        }
    )
    doubt = doubt_scores(trials).set_index(trials["trial"])
    assert doubt.loc["ok", "doubt"] == pytest.approx(0.2)  # w/d ± 0.01 = 0.2 of 0.05
    assert doubt.loc["amb", "doubt_outcome"] == 1.0 == doubt.loc["unf", "doubt_outcome"]
    assert doubt.loc["noarch", "doubt_outcome"] == 0.5
    assert doubt.loc["werr", "doubt_w_err"] == 1.0  # ± 0.05 in w/d
    assert doubt.loc["few", "doubt_few"] == pytest.approx(0.5)  # 25 of half the median
    assert doubt["doubt"].idxmax() in ("amb", "unf")


def test_report_of_a_folder_without_trials_is_one_line(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "trials.csv" in err


@pytest.mark.xdist_group("report_analysis")
def test_clicks_sort_the_table_and_open_a_trial(analysis, tmp_path):
    """Driven through chromedriver: a header click sorts, a thumbnail opens its viewer."""
    webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is not installed")
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By

    browser, driver = _chromium(), shutil.which("chromedriver")
    if browser is None or driver is None:
        pytest.skip("no chromium/chromedriver on PATH (apt-get install chromium chromium-driver)")
    page = write_report(analysis, tmp_path / "click.html").path
    options = webdriver.ChromeOptions()
    options.binary_location = browser
    for flag in (*CHROMIUM_FLAGS, f"--user-data-dir={tmp_path / 'profile'}"):
        options.add_argument(flag)
    session = webdriver.Chrome(service=Service(driver), options=options)
    try:
        session.get(page.resolve().as_uri())
        names = [th.text for th in session.find_elements(By.CSS_SELECTOR, "#trials-table th")]
        column = names.index("n_remaining")

        def values():
            rows = session.find_elements(By.CSS_SELECTOR, "#trials-table tbody tr")
            cells = [r.find_elements(By.TAG_NAME, "td")[column] for r in rows]
            return [float(c.get_attribute("data-value")) for c in cells]

        header = session.find_elements(By.CSS_SELECTOR, "#trials-table th")[column]
        header.click()
        assert values() == sorted(values()) and len(set(values())) > 1
        header.click()
        assert values() == sorted(values(), reverse=True)
        first = session.find_elements(By.CSS_SELECTOR, "#trials-table tbody tr")[0]
        viewer_id = first.find_element(By.CSS_SELECTOR, "a").get_attribute("href").split("#")[1]
        assert not session.find_element(By.ID, viewer_id).is_displayed()
        first.find_element(By.CSS_SELECTOR, "img.thumb").click()
        assert session.find_element(By.ID, viewer_id).is_displayed()
        widths = session.execute_script(
            "return Array.from(document.querySelectorAll('.viewer:target img'))"
            ".map(function (img) { return img.naturalWidth; })"
        )
        assert len(widths) == 2 and min(widths) > 0  # the full overlay and particles left
    finally:
        session.quit()


@pytest.mark.parametrize("median, expected", [(0.9, 0.0), (0.75, 0.0), (0.6, 0.6), (0.5, 1.0)])
def test_low_detection_scores_raise_doubt(tmp_path, median, expected):
    trial = tmp_path / "video" / "trial_01"
    trial.mkdir(parents=True)
    scores = np.array([median - 0.05, median, median + 0.05])
    detections = pd.DataFrame(
        {"frame": [0, 0, 1], "x": [1.0, 5.0, 9.0], "y": 1.0, "r": 2.0, "score": scores}
    )
    tables.write_table(detections, trial / "detections.parquet", kind="detections")
    trials = pd.DataFrame(
        {"trial": ["video#1"], "kind": "experiment", "outcome": "drained", "n_initial": [50]}
    )
    doubt = doubt_scores(trials, tmp_path)
    assert doubt["median_score"].item() == pytest.approx(median)
    assert doubt["doubt_score"].item() == pytest.approx(expected)
    assert ("low detection score" in doubt["reasons"].item()) == (expected > 0)


def test_w_err_is_in_px_whatever_the_length_unit(tmp_path):
    _one_particle_arch(tmp_path, 9.5)  # its tracks record an exit of 20 px
    trials = pd.DataFrame(
        {
            "trial": ["video#1", "video#1"],
            "kind": "experiment",
            "outcome": "drained",
            "n_initial": 50,
            "w": [2.0, 20.0],  # the same exit in mm (--scale 0.1mm) and in px
            "w_over_d": 1.25,
            "w_err": 0.4,  # px
            "length_unit": ["mm", "px"],
        }
    )
    doubt = doubt_scores(trials, tmp_path)
    # σ(w/d) = 1.25 × 0.4 / 20 = 0.025 either way: half of SIGMA_WD_REF
    assert doubt["sigma_w_over_d"].tolist() == pytest.approx([0.025, 0.025])
    assert doubt["doubt_w_err"].tolist() == pytest.approx([0.5, 0.5])
