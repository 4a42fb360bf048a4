"""Rheometer analysis of the particles: Young's modulus, Poisson ratio, friction.

- :mod:`clogkit.rheo.hertz`: Hertz fits of sphere-compression curves (two plates or one
  contact), contact point found jointly with E and the baseline, plateau check.
- :mod:`clogkit.rheo.afm`: AFM indentation: tip–sample separation, approach segment,
  Hertz per curve, force-map tables.
- :mod:`clogkit.rheo.poisson`: ν from strain tables or side-view images of a cube.
- :mod:`clogkit.rheo.friction`: μ = τ / (2 N R) on the steady-sliding part of a record.
- :mod:`clogkit.rheo.repeats`: mean ± sample sd over repeat files.
- :mod:`clogkit.rheo.synthetic`: curves, images and export files with known truth.
- :mod:`clogkit.rheo.plots`: plots of each fit.

Files are read by :func:`clogkit.io.rheometer.read_rheometer` and, for AFM curves,
:func:`clogkit.io.afm.read_afm`.
"""

from clogkit.rheo.afm import (
    approach_curve,
    fit_afm_curve,
    fit_afm_curves,
    tip_sample_separation,
)
from clogkit.rheo.friction import FrictionFit, fit_friction, fit_friction_table
from clogkit.rheo.hertz import (
    GEOMETRIES,
    HertzFit,
    compression_curve,
    effective_modulus,
    fit_hertz,
    fit_hertz_table,
    hertz_force,
    hertz_plateau,
    hertz_prefactor,
)
from clogkit.rheo.poisson import (
    PoissonFit,
    check_poisson_range,
    fit_poisson,
    fit_poisson_table,
    measure_cube,
    measure_cube_sequence,
    poisson_from_frames,
    strain_convention,
    strains_from_dimensions,
)
from clogkit.rheo.repeats import Summary, format_summary, summarize

__all__ = [
    "GEOMETRIES",
    "FrictionFit",
    "HertzFit",
    "PoissonFit",
    "Summary",
    "approach_curve",
    "check_poisson_range",
    "compression_curve",
    "effective_modulus",
    "fit_afm_curve",
    "fit_afm_curves",
    "fit_friction",
    "fit_friction_table",
    "fit_hertz",
    "fit_hertz_table",
    "fit_poisson",
    "fit_poisson_table",
    "format_summary",
    "hertz_force",
    "hertz_plateau",
    "hertz_prefactor",
    "measure_cube",
    "measure_cube_sequence",
    "poisson_from_frames",
    "strain_convention",
    "strains_from_dimensions",
    "summarize",
    "tip_sample_separation",
]
