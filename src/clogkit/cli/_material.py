"""``--material emulsion|hydrogel`` (one word for the particle material), with the old
``--style`` kept as a hidden, deprecated alias so that existing scripts keep working."""

from __future__ import annotations

import warnings

import click

from clogkit.tables import MATERIALS


def material_option(*, multiple: bool, help: str):
    """Add ``--material`` (and the hidden alias ``--style``) to a click command.

    The command receives ``material`` (None, or a tuple with ``multiple``) and
    ``style_alias``; :func:`resolve_material` merges them. Left out, the material is
    None (the library's default decides).
    """

    def add(command):
        command = click.option(
            "--style",
            "style_alias",
            type=click.Choice(MATERIALS),
            multiple=multiple,
            default=() if multiple else None,
            hidden=True,
            help="Deprecated: --material.",
        )(command)
        return click.option(
            "--material",
            "material",
            type=click.Choice(MATERIALS),
            multiple=multiple,
            default=() if multiple else None,
            help=help,
        )(command)

    return add


def resolve_material(material, style_alias):
    """``--material``, or the deprecated ``--style`` (with a note) when only that is given."""
    from clogkit.errors import ClogkitWarning, ParameterError

    if not style_alias:
        return material
    if material and material != style_alias:
        raise ParameterError(
            f"--style is the old name of --material: give one, got --material {material} "
            f"and --style {style_alias}"
        )
    warnings.warn("--style is deprecated: use --material", ClogkitWarning, stacklevel=2)
    return style_alias


__all__ = ["MATERIALS", "material_option", "resolve_material"]
