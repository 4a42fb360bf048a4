"""Clogging statistics, sigmoid fits, softness δ/d and figures.

- :mod:`clogkit.analysis.pclog`: P_clog tables from trials (or ready counts), binomial
  intervals, sigmoid fits per series.
- :mod:`clogkit.analysis.sigmoid`: the fits themselves (least squares and maximum
  likelihood, with confidence intervals); pure NumPy/SciPy.
- :mod:`clogkit.analysis.softness`: δ/d from Hertz (hydrogels) and for the bubble model
  (the paper's convention and the model's own self-weight deformation).
- :mod:`clogkit.analysis.plots`: the figures (each returns a matplotlib Axes).
- :mod:`clogkit.analysis.survival`: the per-particle clog rate (censored maximum
  likelihood of the particles passed before a clog), free of N where its model holds.
- :mod:`clogkit.analysis.collapse`: the points of the softness collapse, with error bars
  on both axes.

The sigmoid function itself is :func:`clogkit.analysis.sigmoid.sigmoid` (not re-exported
here, so that ``clogkit.analysis.sigmoid`` stays the module).
"""

from clogkit.analysis.collapse import collapse_points, hertz_softness
from clogkit.analysis.pclog import (
    binomial_interval,
    fit_pclog,
    outcome_trials,
    pclog_from_counts,
    pclog_table,
    poisson_error,
    skipped_outcomes,
)
from clogkit.analysis.sigmoid import (
    SigmoidFit,
    fit_sigmoid,
    fit_sigmoid_ls,
    fit_sigmoid_mle,
)
from clogkit.analysis.softness import (
    bubble_delta_over_d,
    bubble_delta_over_d_model,
    bubble_delta_over_d_paper,
    hertz_delta_over_d,
    hertz_self_weight_deformation,
    inplane_gravity,
)
from clogkit.analysis.survival import clog_rate, pclog_at, per_particle_table

__all__ = [
    "SigmoidFit",
    "binomial_interval",
    "bubble_delta_over_d",
    "bubble_delta_over_d_model",
    "bubble_delta_over_d_paper",
    "clog_rate",
    "collapse_points",
    "fit_pclog",
    "fit_sigmoid",
    "fit_sigmoid_ls",
    "fit_sigmoid_mle",
    "hertz_delta_over_d",
    "hertz_self_weight_deformation",
    "hertz_softness",
    "inplane_gravity",
    "outcome_trials",
    "pclog_at",
    "pclog_from_counts",
    "pclog_table",
    "per_particle_table",
    "poisson_error",
    "skipped_outcomes",
]
