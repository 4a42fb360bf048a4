"""``clogkit softness``: δ/d, a particle's deformation under its own weight over its size."""

from __future__ import annotations

import json

import click


@click.group(name="softness")
def command():
    """Softness δ/d: Hertz self-weight deformation, or the bubble model's from g/F0."""


@command.command(name="hertz")
@click.option("--E", "young", required=True, help="Young's modulus with unit, e.g. 140kPa.")
@click.option("--nu", type=float, required=True, help="Poisson ratio, e.g. 0.27.")
@click.option("--d", "diameter", required=True, help="Particle diameter with unit, e.g. 13.1mm.")
@click.option(
    "--rho",
    "density",
    required=True,
    help="Density; a bare number is kg/m³ (e.g. 1000 or 1g/cm3).",
)
@click.option(
    "--tilt",
    "tilts",
    type=float,
    multiple=True,
    help="Chamber tilt to the horizontal, degrees (repeat for several; default 90): "
    "in-plane gravity g0 sin θ.",
)
@click.option("--g0", default="9.80665m/s2", show_default=True, help="Gravity, with unit.")
@click.option(
    "--g-factor",
    type=float,
    default=1.0,
    show_default=True,
    help="Multiple of g0 (e.g. 20 for a centrifuge at 20 g).",
)
@click.option("--json", "as_json", is_flag=True, help="One JSON line per tilt.")
def hertz(young, nu, diameter, density, tilts, g0, g_factor, as_json):
    """Hertz δ/d of a sphere resting on a rigid plane: (1/6)πd³ρg = (4/3)E*(d/2)^½δ^{3/2}."""
    from clogkit.analysis.softness import (
        effective_modulus,
        hertz_self_weight_deformation,
        inplane_gravity,
    )
    from clogkit.errors import ParameterError
    from clogkit.io.atomic import to_jsonable
    from clogkit.units import parse_quantity

    e = parse_quantity(young, "pressure")
    d = parse_quantity(diameter, "length")
    rho = parse_quantity(density, "density", default_unit="kg/m3")
    if not g_factor > 0:
        raise ParameterError(f"--g-factor must be positive, got {g_factor!r}")
    gravity0 = parse_quantity(g0, "acceleration") * g_factor
    e_star = effective_modulus(e, nu)
    for tilt in tilts or (90.0,):
        g = float(inplane_gravity(gravity0, tilt))
        delta = float(hertz_self_weight_deformation(e, nu, d, rho, g))
        if as_json:
            click.echo(
                json.dumps(
                    to_jsonable(
                        {
                            "model": "hertz",
                            "delta_over_d": delta / d,
                            "delta_m": delta,
                            "tilt_deg": tilt,
                            "g_m_s2": g,
                            "E_Pa": e,
                            "nu": nu,
                            "E_star_Pa": e_star,
                            "d_m": d,
                            "rho_kg_m3": rho,
                        }
                    )
                )
            )
        else:
            click.echo(
                f"Hertz self-weight deformation at tilt {tilt:g}° (g = {g:.4g} m/s²): "
                f"δ/d = {delta / d:.3g} (δ = {delta * 1e6:.4g} µm; "
                f"E* = {e_star / 1e3:.4g} kPa)"
            )


@command.command(name="bubble")
@click.option(
    "--g-over-f0",
    "values",
    type=float,
    multiple=True,
    required=True,
    help="g/F0 (= ρ g ⟨R⟩²/F0); repeat for several.",
)
@click.option(
    "--convention",
    type=click.Choice(["paper", "model"]),
    default="paper",
    show_default=True,
    help="paper: the paper's δ/d = 2 g/F0 (its Fig. 6); model: the model's own "
    "self-weight deformation (g/F0)/(2(1+g/F0)).",
)
@click.option("--json", "as_json", is_flag=True, help="One JSON line per g/F0.")
def bubble(values, convention, as_json):
    """Bubble-model δ/d from g/F0, in the named convention."""
    from clogkit.analysis.softness import CONVENTIONS, bubble_delta_over_d
    from clogkit.io.atomic import to_jsonable

    other = "model" if convention == "paper" else "paper"
    for value in values:
        chosen = float(bubble_delta_over_d(value, convention=convention))
        alternative = float(bubble_delta_over_d(value, convention=other))
        if as_json:
            click.echo(
                json.dumps(
                    to_jsonable(
                        {
                            "model": "bubble",
                            "g_over_f0": value,
                            "convention": convention,
                            "definition": CONVENTIONS[convention],
                            "delta_over_d": chosen,
                        }
                    )
                )
            )
        else:
            click.echo(
                f"g/F0 = {value:g}: δ/d = {chosen:.3g} ({CONVENTIONS[convention]}; "
                f"the {other} convention gives {alternative:.3g})"
            )
