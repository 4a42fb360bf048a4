"""``clogkit rheo``: Young's modulus, Poisson ratio and friction from rheometer files.

Each subcommand fits every FILE, prints one line per file and a summary line (mean ±
sample sd over the files, as the paper reports repeats); with ``--json`` the lines are
JSON objects instead (one per file, then ``{"summary": ..., "mean", "sd", "n"}``). With
``--out DIR`` it also writes a plot per file and a JSON record of all results with
provenance.
"""

from __future__ import annotations

import json
from pathlib import Path

import click

from clogkit.errors import ParameterError

_IMAGE_SUFFIXES = {
    ".tif",
    ".tiff",
    ".avi",
    ".mp4",
    ".mov",
    ".mkv",
    ".png",
    ".jpg",
    ".jpeg",
    ".bmp",
}


def _length(text: str, option: str) -> float:
    from clogkit.units import parse_quantity

    try:
        value = parse_quantity(text, "length")
    except ParameterError as exc:
        raise click.BadParameter(str(exc), param_hint=option) from None
    if not value > 0:
        raise click.BadParameter(f"must be positive, got {text!r}", param_hint=option)
    return value


def _force(text: str | None, option: str) -> float | None:
    from clogkit.units import parse_quantity

    if text is None:
        return None
    try:
        return parse_quantity(text, "force")
    except ParameterError as exc:
        raise click.BadParameter(str(exc), param_hint=option) from None


def _emit_json(record: dict) -> None:
    from clogkit.io.atomic import to_jsonable

    click.echo(json.dumps(to_jsonable(record), allow_nan=False))


def _unique_stems(paths: list[Path]) -> list[str]:
    seen: dict[str, int] = {}
    stems = []
    for path in paths:
        stem = path.stem or path.name
        count = seen.get(stem, 0)
        seen[stem] = count + 1
        stems.append(stem if count == 0 else f"{stem}-{count + 1}")
    return stems


def _save_figure(ax, path: Path) -> None:
    from clogkit.io.atomic import save_figure

    save_figure(ax.figure, path)


def _write_record(
    out: Path | None, name: str, results: list[dict], summary: dict, parameters: dict
) -> None:
    if out is None:
        return
    from clogkit.io.atomic import atomic_write_json, provenance

    atomic_write_json(
        out / name, {"results": results, "summary": summary, "provenance": provenance(parameters)}
    )


def _summary_record(quantity: str, values: list[float], unit: str) -> dict:
    from clogkit.rheo.repeats import summarize

    summary = summarize(values)
    return {
        "summary": quantity,
        "mean": summary.mean,
        "sd": summary.sd,
        "n": summary.n,
        "unit": unit,
    }


def _summary_text(quantity: str, values: list[float], scale: float, unit: str) -> str:
    from clogkit.rheo.repeats import format_summary, summarize

    return (
        f"{quantity} = {format_summary(summarize(values), scale=scale, unit=unit)}"
        " (mean ± sample sd over files)"
    )


@click.group(name="rheo")
def command() -> None:
    """Fit rheometer measurements: Hertz modulus, Poisson ratio, friction.

    Files are TA TRIOS exports (LIMS [Step] text, or .txt/.csv with [step] blocks),
    Anton Paar RheoCompass exports, or CSVs whose header names quantity and unit, e.g.
    'Gap (mm)', 'Normal force (N)'. Lengths take units: 13.1mm, 40nm.
    """


@command.command(name="hertz")
@click.argument("files", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option("--nu", type=float, required=True, help="Poisson ratio of the particle.")
@click.option(
    "--geometry",
    type=click.Choice(["two-plates", "sphere-on-flat"]),
    default="two-plates",
    show_default=True,
    help="two-plates: sphere between parallel plates (plate travel = 2δ); "
    "sphere-on-flat: one contact of radius R.",
)
@click.option("--diameter", help="Particle diameter with unit, e.g. 13.1mm.")
@click.option("--radius", help="Sphere (or indenter) radius with unit, e.g. 6.55mm.")
@click.option(
    "--max-strain",
    type=float,
    help="Cap the fit range at this strain (travel past contact over the diameter).",
)
@click.option("--max-force", help="Cap the fit range at this force above baseline, e.g. 0.5N.")
@click.option("--step", help="Step to fit, by name or 0-based index.")
@click.option(
    "--separation-range",
    nargs=2,
    help="AFM: fit only approach points with a tip-sample separation in this range, "
    "e.g. 17um 19um (default: the whole approach segment).",
)
@click.option(
    "--spring-constant",
    type=float,
    help="AFM: cantilever spring constant (N/m), for files that do not record it.",
)
@click.option(
    "--sensitivity",
    type=float,
    help="AFM: deflection sensitivity (m/V), for files with deflection in volts.",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder for plots (<file>_hertz.png), plateau tables "
    "(<file>_plateau.csv), AFM maps (<file>_map.csv, <file>_map.png) and hertz.json.",
)
@click.option("--json", "as_json", is_flag=True, help="Print JSON lines.")
def hertz_command(
    files,
    nu,
    geometry,
    diameter,
    radius,
    max_strain,
    max_force,
    step,
    separation_range,
    spring_constant,
    sensitivity,
    out,
    as_json,
):
    """Young's modulus from Hertz fits of sphere-compression or AFM indentation curves.

    Prints per file E ± standard error, the contact point, the fit range and the rms
    residual; then E as mean ± sample sd over the files (over the curves, for AFM maps).

    AFM files (JPK .jpk-force/.jpk-force-map/.jpk-qi-data, AFM Workshop .csv/.zip,
    NT-MDT .txt, .tab, .h5, .ibw; read by afmformats) are fitted on the approach
    segment of the tip-sample separation with --geometry sphere-on-flat --radius R (the
    tip radius); a force map gives a table of E per curve and a map figure under --out.
    """
    import matplotlib

    matplotlib.use("Agg")

    from clogkit.io.atomic import atomic_path
    from clogkit.io.rheometer import read_rheometer
    from clogkit.rheo.hertz import compression_curve, fit_hertz, hertz_plateau

    if (diameter is None) == (radius is None):
        raise click.UsageError("give exactly one of --diameter or --radius")
    size = (
        {"diameter": _length(diameter, "--diameter")}
        if diameter
        else {"radius": _length(radius, "--radius")}
    )
    force_cap = _force(max_force, "--max-force")
    if max_strain is not None and not max_strain > 0:
        raise click.BadParameter("must be positive", param_hint="--max-strain")
    from clogkit.io.afm import is_afm_file

    window = None
    if separation_range:
        from clogkit.units import parse_quantity

        try:
            window = tuple(parse_quantity(v, "length") for v in separation_range)
        except ParameterError as exc:
            raise click.BadParameter(str(exc), param_hint="--separation-range") from None
        if window[0] == window[1]:
            raise click.BadParameter("the two ends must differ", param_hint="--separation-range")
    stems = _unique_stems(list(files))
    results, values = [], []
    for path, stem in zip(files, stems):
        if is_afm_file(path):
            if geometry != "sphere-on-flat":
                raise click.BadParameter(
                    f"{path} is an AFM indentation curve: one contact, so use "
                    "--geometry sphere-on-flat with --radius the tip radius",
                    param_hint="--geometry",
                )
            afm_results = _hertz_afm(
                path,
                stem,
                nu=nu,
                size=size,
                max_strain=max_strain,
                max_force=force_cap,
                separation_range=window,
                spring_constant=spring_constant,
                sensitivity=sensitivity,
                out=out,
                as_json=as_json,
            )
            results.extend(afm_results)
            values.extend(r["E"] for r in afm_results if r.get("E") is not None)
            continue
        table = read_rheometer(path, step=step, require=("normal_force", "gap|displacement"))
        travel, force, reference_gap = compression_curve(table)
        options = dict(
            nu=nu,
            geometry=geometry,
            max_strain=max_strain,
            max_force=force_cap,
            source=str(path),
            **size,
        )
        fit = fit_hertz(travel, force, reference_gap=reference_gap, **options)
        record = {
            **fit.to_dict(),
            "step": str(table["step"].iloc[0]),
            "layout": table.attrs.get("layout"),
        }
        results.append(record)
        values.append(fit.E)
        if out is not None:
            _save_figure(fit.plot(), out / f"{stem}_hertz.png")
            plateau_options = {k: v for k, v in options.items() if k != "max_strain"}
            plateau = hertz_plateau(travel, force, **plateau_options)
            with atomic_path(out / f"{stem}_plateau.csv") as tmp:
                plateau.to_csv(tmp, index=False)
        if as_json:
            _emit_json(record)
        else:
            gap = (
                f", contact at gap {fit.contact_gap * 1e3:.4g} mm"
                if fit.contact_gap is not None
                else f", contact at travel {fit.contact_point * 1e3:.4g} mm"
            )
            click.echo(
                f"{path}: E = {fit.E / 1e3:.4g} ± {fit.E_err / 1e3:.2g} kPa{gap}, "
                f"{fit.n_points} points, max strain {fit.max_strain:.3g}, "
                f"rms residual {fit.rms_residual * 1e3:.3g} mN"
            )
    summary = _summary_record("E", values, "Pa")
    if as_json:
        _emit_json(summary)
    else:
        click.echo(_summary_text("E", values, 1e3, "kPa"))
    _write_record(
        out,
        "hertz.json",
        results,
        summary,
        {
            "files": [str(f) for f in files],
            "nu": nu,
            "geometry": geometry,
            **size,
            "max_strain": max_strain,
            "max_force": force_cap,
            "step": step,
            "spring_constant": spring_constant,
            "sensitivity": sensitivity,
            "separation_range": window,
        },
    )


def _si_text(value: float, unit: str, digits: int = 4) -> str:
    from clogkit.rheo.plots import si_scale

    scale, label = si_scale([value], unit)
    return f"{value / scale:.{digits}g} {label}"


def _si_pm(value: float, error: float, unit: str) -> str:
    """``value ± error unit`` with one SI prefix, chosen for the value."""
    from clogkit.rheo.plots import si_scale

    scale, label = si_scale([value], unit)
    return f"{value / scale:.4g} ± {error / scale:.2g} {label}"


def _hertz_afm(
    path: Path,
    stem: str,
    *,
    nu: float,
    size: dict,
    max_strain,
    max_force,
    separation_range,
    spring_constant,
    sensitivity,
    out: Path | None,
    as_json: bool,
) -> list[dict]:
    """Fit every curve of one AFM file; print and write its results; return the records."""
    import math

    from clogkit.errors import FitError
    from clogkit.io.afm import read_afm
    from clogkit.io.atomic import atomic_path
    from clogkit.rheo.afm import fit_afm_curve, fit_afm_curves
    from clogkit.rheo.plots import plot_modulus_map

    curves = read_afm(path, spring_constant=spring_constant, sensitivity=sensitivity)
    radius = size["radius"] if "radius" in size else size["diameter"] / 2.0
    options = dict(
        nu=nu,
        radius=radius,
        max_strain=max_strain,
        max_force=max_force,
        separation_range=separation_range,
    )
    meta = {
        "format": curves[0].attrs.get("format"),
        "spring_constant": curves[0].attrs.get("spring_constant"),
        "preprocessing": "tip-sample separation (height + force/k), approach segment, "
        "baseline and contact point fitted jointly with E",
    }
    if len(curves) == 1:
        fit, contact = fit_afm_curve(curves[0], source=str(path), **options)
        record = {
            **fit.to_dict(),
            "contact_separation": contact,
            "curve": 0,
            "layout": "afm",
            **meta,
        }
        if out is not None:
            _save_figure(fit.plot(), out / f"{stem}_hertz.png")
        if as_json:
            _emit_json(record)
        else:
            click.echo(
                f"{path}: E = {_si_pm(fit.E, fit.E_err, 'Pa')}, "
                f"contact at separation {_si_text(contact, 'm')}, {fit.n_points} "
                f"approach points, max strain {fit.max_strain:.3g}, rms residual "
                f"{_si_text(fit.rms_residual, 'N', 3)}"
            )
        return [record]

    from clogkit.progress import Progress

    with Progress(len(curves), desc="curves", unit="curve", enabled=not as_json) as bar:
        table = fit_afm_curves(curves, progress=lambda _done, _total: bar.update(1), **options)
    fitted = table[table["E"].notna()]
    if fitted.empty:
        raise FitError(
            f"{path}: none of the {len(table)} curves could be fitted ({table['error'].iloc[0]})"
        )
    if out is not None:
        with atomic_path(out / f"{stem}_map.csv") as tmp:
            table.to_csv(tmp, index=False)
        _save_figure(
            plot_modulus_map(table, title=f"{path.name}: Hertz E per curve"),
            out / f"{stem}_map.png",
        )
    records = []
    for row in table.to_dict(orient="records"):
        record = {"file": str(path), **row, "layout": "afm-map", **meta}
        if isinstance(record["E"], float) and math.isnan(record["E"]):
            record["E"] = None
        records.append(record)
        if as_json:
            _emit_json(record)
    if not as_json:
        median = float(fitted["E"].median())
        q1, q3 = (float(v) for v in fitted["E"].quantile([0.25, 0.75]))
        written = f"; table and map in {out}" if out is not None else ""
        click.echo(
            f"{path}: force map of {len(table)} curves, {len(fitted)} fitted: E median "
            f"{_si_text(median, 'Pa')} (quartiles {_si_text(q1, 'Pa')} to "
            f"{_si_text(q3, 'Pa')}){written}"
        )
    return records


def _poisson_one(path: Path, progress: bool, convention: str, allow_auxetic: bool):
    from clogkit.rheo.poisson import check_poisson_range, fit_poisson_table, poisson_from_frames

    if path.is_dir() or path.suffix.lower() in _IMAGE_SUFFIXES:
        from clogkit.io.video import open_video

        with open_video(path) as frames:
            fit, _table = poisson_from_frames(frames, progress=progress, source=str(path))
        return check_poisson_range(fit, allow_auxetic=allow_auxetic), "images"
    from clogkit.io.rheometer import read_strain_table

    fit = fit_poisson_table(
        read_strain_table(path),
        source=str(path),
        convention=convention,
        allow_auxetic=allow_auxetic,
    )
    return fit, "table"


@command.command(name="poisson")
@click.argument("files", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "--strain-convention",
    type=click.Choice(["auto", "signed", "magnitudes"]),
    default="auto",
    show_default=True,
    help="How strain columns give compression: signed (vertical strain negative) or "
    "magnitudes (both positive). auto: from column names ('compressive', 'magnitude') "
    "and the signs of the data; the one used is printed and recorded.",
)
@click.option(
    "--allow-auxetic",
    is_flag=True,
    help="Accept a negative Poisson ratio (down to -1); without it nu < 0 is an error.",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder for plots (<file>_poisson.png) and poisson.json.",
)
@click.option("--json", "as_json", is_flag=True, help="Print JSON lines.")
def poisson_command(files, strain_convention, allow_auxetic, out, as_json):
    """Poisson ratio from strain tables or side-view images of a compressed cube.

    A FILE is a CSV with vertical and horizontal strain columns (or height and width
    columns), or an image folder, TIFF stack or video of the cube between the plates
    (height and width measured by edge detection, strains relative to the first frame).
    nu outside [0, 0.5] (by more than twice its standard error) is an error with the
    reason, unless --allow-auxetic (then [-1, 0.5]).
    """
    import matplotlib

    matplotlib.use("Agg")

    stems = _unique_stems(list(files))
    results, values = [], []
    for path, stem in zip(files, stems):
        fit, kind = _poisson_one(
            path, progress=not as_json, convention=strain_convention, allow_auxetic=allow_auxetic
        )
        record = {**fit.to_dict(), "input": kind}
        results.append(record)
        values.append(fit.nu)
        if out is not None:
            _save_figure(fit.plot(), out / f"{stem}_poisson.png")
        if as_json:
            _emit_json(record)
        else:
            click.echo(
                f"{path}: nu = {fit.nu:.4g} ± {fit.nu_err:.2g} ({fit.n_points} points "
                f"from {kind}, max strain {fit.max_strain:.3g}, "
                f"R² = {fit.r_squared:.4f}; strains read as {fit.convention}: "
                f"{fit.convention_reason})"
            )
    summary = _summary_record("nu", values, "")
    if as_json:
        _emit_json(summary)
    else:
        click.echo(_summary_text("nu", values, 1.0, ""))
    _write_record(
        out,
        "poisson.json",
        results,
        summary,
        {
            "files": [str(f) for f in files],
            "strain_convention": strain_convention,
            "allow_auxetic": allow_auxetic,
        },
    )


@command.command(name="friction")
@click.argument("files", nargs=-1, required=True, type=click.Path(path_type=Path))
@click.option(
    "--radius", required=True, help="Distance of each particle from the rheometer axis, e.g. 20mm."
)
@click.option("--step", help="Step to use, by name or 0-based index.")
@click.option(
    "--steady-start", type=float, help="Start of steady sliding (s), instead of detecting it."
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    help="Folder for plots (<file>_friction.png) and friction.json.",
)
@click.option("--json", "as_json", is_flag=True, help="Print JSON lines.")
def friction_command(files, radius, step, steady_start, out, as_json):
    """Friction coefficient mu = tau / (2 N R) on the steady-sliding part of each record.

    The static peak and start-up transient are excluded; prints mu ± its spread (sd over
    the steady points), then mu as mean ± sample sd over the files.
    """
    import matplotlib

    matplotlib.use("Agg")

    from clogkit.io.rheometer import read_rheometer
    from clogkit.rheo.friction import fit_friction_table

    arm = _length(radius, "--radius")
    stems = _unique_stems(list(files))
    results, values = [], []
    for path, stem in zip(files, stems):
        table = read_rheometer(path, step=step, require=("torque", "normal_force"))
        fit = fit_friction_table(table, radius=arm, steady_start=steady_start, source=str(path))
        record = {**fit.to_dict(), "step": str(table["step"].iloc[0])}
        results.append(record)
        values.append(fit.mu)
        if out is not None:
            _save_figure(fit.plot(), out / f"{stem}_friction.png")
        if as_json:
            _emit_json(record)
        else:
            click.echo(
                f"{path}: mu = {fit.mu:.3g} ± {fit.mu_sd:.2g} (sd over "
                f"{fit.n_points} steady points from t = {fit.t_start:.3g} s; "
                f"static peak {fit.static_mu:.3g})"
            )
    summary = _summary_record("mu", values, "")
    if as_json:
        _emit_json(summary)
    else:
        click.echo(_summary_text("mu", values, 1.0, ""))
    _write_record(
        out,
        "friction.json",
        results,
        summary,
        {
            "files": [str(f) for f in files],
            "radius": arm,
            "step": step,
            "steady_start": steady_start,
        },
    )
