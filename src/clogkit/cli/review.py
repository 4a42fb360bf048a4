"""``clogkit review``: record a correction of a trial in ``corrections.csv``."""

from __future__ import annotations

import click


def _pairs(values: tuple[str, ...]) -> dict[str, str]:
    from clogkit.errors import ParameterError

    out = {}
    for text in values:
        name, sep, value = text.partition("=")
        if not sep or not name.strip():
            raise ParameterError(f"--set needs FIELD=VALUE (e.g. outcome=drained), got {text!r}")
        out[name.strip()] = value.strip()
    return out


def _show(value) -> str:
    return "(empty)" if value is None else str(value)


@click.command(name="review")
@click.argument("folder", type=click.Path(exists=True))
@click.option("--trial", "trial", default=None, help="Trial id (the trial column of trials.csv).")
@click.option(
    "--set",
    "values",
    multiple=True,
    metavar="FIELD=VALUE",
    help="New value of a column, e.g. outcome=drained or arch_size=4 (repeatable).",
)
@click.option("--reason", default=None, help="What you saw (required with --set).")
@click.option("--who", default=None, help="Who corrects (default: your login name).")
def command(folder, trial, values, reason, who):
    """Correct trials of an analysis or sweep FOLDER; without --set, list the corrections.

    Each --set appends one row (trial, field, value, reason, who, when) to
    FOLDER/corrections.csv, beside trials.csv. The analysis never rewrites that file;
    clogkit pclog and clogkit report apply it and say how many rows it changed. The whole
    file is checked against trials.csv before it is written: an unknown trial or field, or
    a value the column cannot hold, is an error and nothing is written.
    """
    import logging

    from clogkit.corrections import add_corrections, corrections_path, read_trials, trials_path
    from clogkit.errors import ParameterError

    log = logging.getLogger("clogkit")
    if not values:
        if trial is not None or reason is not None:
            raise ParameterError("--trial and --reason go with --set FIELD=VALUE")
        _, report = read_trials(folder)
        if report.path is None:
            click.echo(f"no corrections yet ({corrections_path(trials_path(folder))})")
            return
        for name, fields in report.changed.items():
            changes = ", ".join(
                f"{k}: {_show(old)} -> {_show(new)}" for k, (old, new) in fields.items()
            )
            click.echo(f"{name}: {changes}")
        click.echo(report.summary())
        return
    if trial is None:
        raise ParameterError("--set needs --trial ID")
    if not reason or not reason.strip():
        raise ParameterError('--set needs --reason "what you saw"')
    path, report = add_corrections(folder, trial, _pairs(values), reason=reason, who=who)
    changed = report.changed.get(str(trial), {})
    if changed:
        for name, (old, new) in changed.items():
            click.echo(f"{trial}: {name} {_show(old)} -> {_show(new)}")
    else:
        log.warning("%s: the values set are those the analysis gave; nothing changes", trial)
    click.echo(
        f"wrote {path} ({report.n_corrections} correction(s), "
        f"{report.rows_changed} trial row(s) changed)"
    )
