"""No bytes crash a reader: every rheometer and AFM reader, on random bytes, truncations of
real files and malformed variants, either reads or raises the one-line user error.

The examples are bounded (a few dozen per reader) so the whole module runs in seconds.
"""

from __future__ import annotations

import codecs
import io
import zipfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from clogkit.cli.main import main
from clogkit.errors import ClogkitError
from clogkit.io.afm import is_afm_file, read_afm
from clogkit.io.rheometer import detect_layout, read_rheometer, read_strain_table

HERE = Path(__file__).parent
RHEO = HERE / "data" / "rheo"
AFM = HERE / "data" / "afm"
SHARED = HERE.parent.parent / "shared" / "formats"

REAL_TEXT = sorted(RHEO.glob("*.csv")) + sorted(RHEO.glob("*.txt"))
REAL_AFM = [
    AFM / "fmt-jpk-fd_spot3-0192.jpk-force",
    AFM / "fmt-afm-workshop-fd_single_2018-08-01_13.06.09.csv",
    AFM / "fmt-ntmdt-txt-fd_2015_01_17_gel4-0.1_mQ_adh_6B_Curve_DFL_Height_51.txt",
    AFM / "afmformats-export_jpk-qi-data-curve0.tab",
]
AFM_OPTIONS = {"spring_constant": 0.05, "sensitivity": 5e-8}
SUFFIXES = [".csv", ".txt", ".tab", ".jpk-force", ".zip", ".h5"]

FUZZ = settings(
    max_examples=30,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)


def _every_reader(path: Path) -> None:
    """Call each reader on ``path``; only a ClogkitError may come out."""
    for read in (
        detect_layout,
        lambda p: read_rheometer(p, require=("normal_force", "gap|displacement")),
        read_strain_table,
        lambda p: read_afm(p, **AFM_OPTIONS),
        is_afm_file,
    ):
        try:
            read(path)
        except ClogkitError as exc:
            message = str(exc)
            assert "\n" not in message.strip()
            assert message.startswith(str(path)) or "must be" in message


def _write(tmp_path: Path, name: str, data: bytes) -> Path:
    path = tmp_path / name
    path.write_bytes(data)
    return path


@FUZZ
@given(data=st.binary(max_size=2000), suffix=st.sampled_from(SUFFIXES))
def test_random_bytes(tmp_path, data, suffix):
    _every_reader(_write(tmp_path, f"random{suffix}", data))


@FUZZ
@given(
    body=st.binary(max_size=600),
    bom=st.sampled_from([codecs.BOM_UTF16_LE, codecs.BOM_UTF16_BE, b"", b"\x00"]),
    suffix=st.sampled_from([".csv", ".txt"]),
)
def test_bytes_that_look_like_utf16(tmp_path, body, bom, suffix):
    # Zero bytes every other position (or a BOM) make the reader guess UTF-16.
    spaced = bytes(b for pair in zip(body, b"\x00" * len(body)) for b in pair)
    _every_reader(_write(tmp_path, f"utf16{suffix}", bom + spaced + b"\x00\xd8"))


@FUZZ
@given(
    source=st.sampled_from(REAL_TEXT + REAL_AFM),
    fraction=st.floats(min_value=0.0, max_value=1.0),
)
def test_truncations_of_real_files(tmp_path, source, fraction):
    raw = source.read_bytes()
    cut = raw[: int(len(raw) * fraction)]
    _every_reader(_write(tmp_path, "cut_" + source.name, cut))


@FUZZ
@given(
    source=st.sampled_from(REAL_TEXT),
    position=st.floats(min_value=0.0, max_value=1.0),
    insert=st.sampled_from(
        [b"nan", b"inf", b"-inf", b"\x00", b"\xff\xfe", b'"', b"\r", b"[step]\n", b";;;", b"1e999"]
    ),
)
def test_malformed_text_variants(tmp_path, source, position, insert):
    raw = source.read_bytes()
    at = int(len(raw) * position)
    _every_reader(_write(tmp_path, source.name, raw[:at] + insert + raw[at:]))


@FUZZ
@given(
    names=st.lists(
        st.sampled_from(["a.txt", "header.properties", "x.csv", "data/"]), max_size=3, unique=True
    ),
    payload=st.binary(max_size=200),
    suffix=st.sampled_from([".jpk-force", ".zip", ".jpk-force-map", ".jpk-qi-data"]),
)
def test_zips_that_are_not_jpk(tmp_path, names, payload, suffix):
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name in names:
            archive.writestr(name, payload)
    _every_reader(_write(tmp_path, "archive" + suffix, buffer.getvalue()))


def test_one_megabyte_line_and_nan_inf_values(tmp_path):
    long = _write(tmp_path, "long.csv", b"Gap (mm),Force (N)\n" + b"1," * 500_000 + b"\n")
    _every_reader(long)
    nan = _write(
        tmp_path,
        "naninf.csv",
        b"Gap (mm),Force (N)\n" + b"".join(b"%d,nan\n" % i for i in range(20)) + b"1,inf\n",
    )
    with pytest.raises(ClogkitError):
        read_rheometer(nan, require=("normal_force", "gap"))


@pytest.mark.parametrize(
    "content, problem",
    [
        (codecs.BOM_UTF16_LE + b"\x00\xd8\x00\xd8", "UTF-16"),
        (b"A\x00B\x00\x00\xd8\x00\xd8" * 10, "UTF-16"),
        (b"PK\x03\x04garbage", "ZIP"),
    ],
)
def test_cli_bad_bytes_one_line_exit_2(tmp_path, capsys, content, problem):
    path = _write(tmp_path, "bad.csv", content)
    out = tmp_path / "out"
    code = main(
        ["rheo", "hertz", str(path), "--nu", "0.5", "--diameter", "1mm", "--out", str(out)]
    )
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert err.count("\n") == 0 and str(path) in err and problem in err
    assert not out.exists() or not any(out.iterdir())


@FUZZ
@given(source=st.sampled_from(REAL_AFM), fraction=st.floats(min_value=0.05, max_value=0.95))
def test_cli_on_truncated_afm_files_exits_0_or_2(tmp_path, source, fraction):
    raw = source.read_bytes()
    path = _write(tmp_path, source.name, raw[: int(len(raw) * fraction)])
    code = main(
        [
            "rheo",
            "hertz",
            str(path),
            "--nu",
            "0.5",
            "--geometry",
            "sphere-on-flat",
            "--radius",
            "10um",
            "--spring-constant",
            "0.05",
            "--sensitivity",
            "5e-8",
        ]
    )
    assert code in (0, 2)


@pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/formats (real exports) not present")
@FUZZ
@given(
    name=st.sampled_from(
        [
            "hermes_ARES_LIMS_export.txt",
            "readrheol_AntonPaar.csv",
            "readrheol_TRIOS_ARG2.txt",
            "readrheol_TRIOS_HR30.csv",
        ]
    ),
    fraction=st.floats(min_value=0.0, max_value=1.0),
)
def test_truncations_of_shared_real_exports(tmp_path, name, fraction):
    raw = (SHARED / name).read_bytes()
    _every_reader(_write(tmp_path, name, raw[: int(len(raw) * fraction)]))
