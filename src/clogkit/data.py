"""The bundled sample data, by name (as :mod:`skimage.data`).

Small synthetic data with a known truth, and three tables quoted from the paper; see
``sample_data/README.md`` for what each file is and how it was made. Every function
returns a path (or a table), so the data go straight into the rest of clogkit:

>>> import clogkit as ck
>>> ck.data.video_names()[:2]
('emulsion_clogged', 'emulsion_drained')
>>> ck.data.truth("hydrogel_clogged")["trial"]["outcome"]
'clogged'
>>> [p.name for p in ck.data.rheometer_files("poisson")]
['poisson_cube1.csv', 'poisson_cube2.csv', 'poisson_cube3.csv', 'poisson_cube4.csv']
>>> table1 = ck.data.paper_table1()
>>> int(table1["n_trials"].sum()), float(table1["w_over_d"].min())
(300, 0.3)

The folder is ``sample_data/`` of the source tree clogkit is installed from (an editable
install), found by :func:`sample_dir`.
"""

from __future__ import annotations

import json
from pathlib import Path

from clogkit.errors import InputError, ParameterError

#: The sample videos (``sample_data/videos/<name>.mp4``), each with its truth file.
VIDEOS = (
    "emulsion_clogged",
    "emulsion_drained",
    "hydrogel_chamber_three_trials",
    "hydrogel_clogged",
    "hydrogel_drained",
)
#: Rheometer file families in ``sample_data/rheometer/`` (``<kind>_*``).
RHEOMETER_KINDS = ("hertz", "poisson", "friction")


def sample_dir() -> Path:
    """``sample_data/`` beside the clogkit sources.

    Raises
    ------
    InputError
        If clogkit is installed without its source tree (the folder is not packaged).
    """
    here = Path(__file__).resolve()
    for parent in here.parents:
        candidate = parent / "sample_data"
        if (candidate / "videos").is_dir():
            return candidate
    raise InputError(
        "sample_data",
        "the bundled sample data was not found next to the clogkit sources "
        "(install clogkit editable from its repository, or run "
        "python sample_data/make_sample_data.py)",
    )


def _pick(name: str, allowed: tuple[str, ...], what: str) -> str:
    if name not in allowed:
        raise ParameterError(f"unknown sample {what} {name!r}; known: {', '.join(allowed)}")
    return name


def video_names() -> tuple[str, ...]:
    """Names of the sample videos, for :func:`video_path` and :func:`truth`."""
    return VIDEOS


def video_path(name: str) -> Path:
    """Path of sample video ``name`` (one of :func:`video_names`), for
    :func:`clogkit.open_video` or :func:`clogkit.analyze_paths`."""
    return sample_dir() / "videos" / f"{_pick(name, VIDEOS, 'video')}.mp4"


def videos_dir() -> Path:
    """The folder of all sample videos (what ``clogkit demo`` analyses)."""
    return sample_dir() / "videos"


def truth(name: str) -> dict:
    """The true trial rows of sample video ``name`` (pixels: d, w, w/d, outcome, arch, ...)."""
    path = sample_dir() / "videos" / f"{_pick(name, VIDEOS, 'video')}.mp4.truth.json"
    return json.loads(path.read_text())


def metadata_path() -> Path:
    """``metadata.csv``: condition columns per sample video (``analyze --metadata``)."""
    return sample_dir() / "metadata.csv"


def rheometer_files(kind: str) -> list[Path]:
    """The sample rheometer exports of one ``kind`` (hertz, poisson, friction), sorted."""
    kind = _pick(kind, RHEOMETER_KINDS, "rheometer kind")
    return sorted((sample_dir() / "rheometer").glob(f"{kind}_*"))


def sim_run_dir() -> Path:
    """A bubble-model run folder as ``clogkit simulate --out`` writes it
    (for :func:`clogkit.load_run`)."""
    return sample_dir() / "sim_run"


def _paper_table(name: str):
    from clogkit.tables import read_table

    return read_table(sample_dir() / name)


def paper_table1():
    """The paper's emulsion Table I as a P_clog counts table
    (``w_over_d, n_trials, n_clogged``)."""
    return _paper_table("paper_table1_emulsion_pclog.csv")


def paper_hydrogel_fits():
    """Sigmoid fits of the paper's Fig. 3(b) (hydrogel, per tilt), with δ/d."""
    return _paper_table("paper_hydrogel_fits.csv")


def paper_simulation_fits():
    """Sigmoid fits of the paper's Fig. 3(c) (bubble model, per g/F0)."""
    return _paper_table("paper_simulation_fits.csv")
