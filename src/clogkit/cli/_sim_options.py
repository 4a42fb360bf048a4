"""The simulator's options, declared once for ``clogkit simulate`` and ``clogkit sweep``.

Every option defaults to None: an option left out is not passed on, so
:class:`clogkit.sim.model.SimParams` decides its value. The defaults shown in ``--help`` and
the allowed choices are read from :mod:`clogkit.sim.model` when they are needed (help shown,
value checked), never restated here, and the model (numba) is not imported while
``clogkit`` starts. :func:`given` collects the options that were given.
"""

from __future__ import annotations

import click

#: The SimParams fields these options set, in the order they are declared.
SIM_FIELDS = ("f0", "n", "wall_angle_deg", "dt", "max_time", "wall_force", "stop")


def model_default(name: str):
    """The default of the :class:`~clogkit.sim.model.SimParams` field ``name``."""
    from dataclasses import MISSING, fields

    from clogkit.sim.model import SimParams

    field = {f.name: f for f in fields(SimParams)}[name]
    if field.default is MISSING:
        raise KeyError(f"SimParams.{name} has no default")
    return field.default


def given(**options) -> dict:
    """The options that were given (not None), to pass on to SimParams."""
    return {name: value for name, value in options.items() if value is not None}


class _ModelOption(click.Option):
    """An option whose help text is built (from the model's defaults) only when shown."""

    def __init__(self, *args, help_from=None, **kwargs):
        super().__init__(*args, **kwargs)
        self._help_from = help_from

    def get_help_record(self, ctx):
        if self._help_from is not None:
            self.help = self._help_from()
        return super().get_help_record(ctx)


class _ModelChoice(click.ParamType):
    """One of the values a :mod:`clogkit.sim.model` constant (a tuple of str) lists."""

    name = "choice"

    def __init__(self, constant: str):
        self.constant = constant

    def choices(self) -> tuple[str, ...]:
        from clogkit.sim import model

        return tuple(getattr(model, self.constant))

    def get_metavar(self, param, *args, **kwargs):
        return "[" + "|".join(self.choices()) + "]"

    def convert(self, value, param, ctx):
        choices = self.choices()
        if value in choices:
            return value
        self.fail(f"{value!r} is not one of {', '.join(repr(c) for c in choices)}.", param, ctx)


def _option(*decls, help_from, **kwargs):
    return click.option(*decls, cls=_ModelOption, default=None, help_from=help_from, **kwargs)


def sim_options(command):
    """Add ``--f0 --n --angle --dt --max-time --wall-force --stop`` to a click command.

    They arrive as the keyword arguments ``f0, n, wall_angle_deg, dt, max_time,
    wall_force, stop`` (the SimParams field names), each None when left out.
    """
    options = [
        _option(
            "--f0",
            "f0",
            type=float,
            help_from=lambda: f"Contact stiffness F0 [default: {model_default('f0'):g}].",
        ),
        _option(
            "--n",
            "n",
            type=int,
            help_from=lambda: f"Number of droplets (per run) [default: {model_default('n')}].",
        ),
        _option(
            "--angle",
            "wall_angle_deg",
            type=float,
            help_from=lambda: (
                "Wall angle to the HORIZONTAL, degrees, in (0, 90) "
                f"[default: {model_default('wall_angle_deg'):g}]."
            ),
        ),
        _option(
            "--dt",
            "dt",
            type=float,
            help_from=lambda: (
                "RK4 time step [default: 0.1, or 1.0 when rho g <R>^2/F0 <= 1e-4, "
                "capped at the RK4 stability bound]; above the bound it is refused."
            ),
        ),
        _option(
            "--max-time",
            "max_time",
            type=float,
            help_from=lambda: "Cap on the simulated time; a run stopped by it is 'unfinished'.",
        ),
        _option(
            "--wall-force",
            "wall_force",
            type=_ModelChoice("WALL_FORCES"),
            help_from=lambda: (
                "Direction of the wall force at the exit corners "
                f"[default: {model_default('wall_force')}]."
            ),
        ),
        _option(
            "--stop",
            "stop",
            type=_ModelChoice("STOP_RULES"),
            help_from=lambda: (
                "Clog criterion: the paper's max speed < "
                f"{model_default('clog_speed'):g} rho g/c, or also the cheaper arch-based early "
                f"stop [default: {model_default('stop')}]."
            ),
        ),
    ]
    for option in reversed(options):
        command = option(command)
    return command


__all__ = ["SIM_FIELDS", "given", "model_default", "sim_options"]
