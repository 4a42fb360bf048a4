"""Plots of rheometer fits. Each takes ``ax=None``, draws, and returns the Axes."""

from __future__ import annotations

import numpy as np
import pandas as pd


def _new_axes(ax, *, residuals: bool = False):
    import matplotlib.pyplot as plt

    if ax is not None:
        return ax, None
    if residuals:
        _fig, (top, bottom) = plt.subplots(
            2,
            1,
            sharex=True,
            figsize=(5.5, 5.0),
            gridspec_kw={"height_ratios": [3, 1], "hspace": 0.05},
        )
        return top, bottom
    _fig, axes = plt.subplots(figsize=(5.0, 4.0))
    return axes, None


_PREFIXES = (
    (1e9, "G"),
    (1e6, "M"),
    (1e3, "k"),
    (1.0, ""),
    (1e-3, "m"),
    (1e-6, "µ"),
    (1e-9, "n"),
    (1e-12, "p"),
    (1e-15, "f"),
)


def si_scale(values, unit: str) -> tuple[float, str]:
    """A power of 1000 and the prefixed unit that put ``max |values|`` in [1, 1000)."""
    values = np.asarray(values, dtype=float)
    finite = np.abs(values[np.isfinite(values)])
    top = float(finite.max()) if finite.size else 0.0
    for scale, prefix in _PREFIXES:
        if top >= scale:
            return scale, prefix + unit
    return (1.0, unit) if top == 0.0 else (_PREFIXES[-1][0], _PREFIXES[-1][1] + unit)


def plot_hertz_fit(fit, ax=None, *, residual_ax=None):
    """Force against plate travel with the Hertz fit, and the residuals below.

    Parameters
    ----------
    fit : clogkit.rheo.hertz.HertzFit
        The fit (it carries its data).
    ax : matplotlib.axes.Axes, optional
        Axes for data and fit. Without it a figure with two stacked Axes is made (the
        residuals go in the lower one).
    residual_ax : matplotlib.axes.Axes, optional
        Axes for the residuals. If ``ax`` is given and this is not, the residuals go in
        an inset along the bottom of ``ax``.

    Returns
    -------
    matplotlib.axes.Axes
        The data-and-fit Axes.
    """
    made_ax, made_residual = _new_axes(ax, residuals=True)
    ax = made_ax
    if residual_ax is None:
        residual_ax = made_residual or ax.inset_axes([0.55, 0.08, 0.42, 0.25])
    depth = fit.travel - fit.contact_point
    length_scale, length_unit = si_scale(depth, "m")
    force_scale, force_unit = si_scale(fit.force - fit.baseline, "N")
    modulus_scale, modulus_unit = si_scale(np.array([fit.E]), "Pa")
    ax.plot(depth / length_scale, fit.force / force_scale, ".", ms=3, color="0.4", label="data")
    grid = np.linspace(fit.travel.min(), fit.travel.max(), 400)
    ax.plot(
        (grid - fit.contact_point) / length_scale,
        fit.model(grid) / force_scale,
        "-",
        color="C3",
        label=f"Hertz ({fit.geometry}): E = {fit.E / modulus_scale:.4g} ± "
        f"{fit.E_err / modulus_scale:.2g} {modulus_unit}",
    )
    ax.axvline(0.0, color="0.7", lw=0.8, ls=":")
    ax.set_ylabel(f"force ({force_unit})")
    ax.legend(loc="upper left", fontsize="small", frameon=False)
    if fit.source:
        ax.set_title(fit.source, fontsize="small")
    residual_ax.axhline(0.0, color="0.7", lw=0.8)
    residual_ax.plot(depth / length_scale, fit.residuals / force_scale, ".", ms=2, color="C0")
    residual_ax.set_ylabel(f"resid. ({force_unit})")
    residual_ax.set_xlabel(f"travel past contact ({length_unit})")
    if made_residual is None and residual_ax is not None and ax is not residual_ax:
        residual_ax.tick_params(labelsize="x-small")
    return ax


def plot_plateau(table: pd.DataFrame, ax=None):
    """E (with its standard error) against the maximum strain of the fit range.

    Parameters
    ----------
    table : pandas.DataFrame
        From :func:`clogkit.rheo.hertz.hertz_plateau`.
    ax : matplotlib.axes.Axes, optional

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax, _ = _new_axes(ax)
    ok = table["E"].notna()
    ax.errorbar(
        table.loc[ok, "max_strain"],
        table.loc[ok, "E"] / 1e3,
        yerr=table.loc[ok, "E_err"] / 1e3,
        fmt="o-",
        ms=4,
        capsize=2,
    )
    ax.set_xlabel("maximum strain in fit range")
    ax.set_ylabel("E (kPa)")
    return ax


def plot_poisson_fit(fit, ax=None):
    """Horizontal against vertical strain with the fitted line (ν = −slope)."""
    ax, _ = _new_axes(ax)
    ev, eh = fit.vertical_strain, fit.horizontal_strain
    ax.plot(ev, eh, "o", ms=3, color="0.4", label="data")
    grid = np.linspace(ev.min(), ev.max(), 50)
    ax.plot(
        grid,
        fit.intercept - fit.nu * grid,
        "-",
        color="C3",
        label=f"ν = {fit.nu:.3f} ± {fit.nu_err:.2g}",
    )
    ax.set_xlabel("vertical strain")
    ax.set_ylabel("horizontal strain")
    ax.legend(fontsize="small", frameon=False)
    return ax


def plot_friction_fit(fit, ax=None):
    """τ / (2 N R) against time, the steady part highlighted with its mean ± sd."""
    ax, _ = _new_axes(ax)
    ax.plot(fit.time, fit.mu_series, "-", lw=0.8, color="0.6", label="τ / 2NR")
    ax.plot(
        fit.time[fit.steady],
        fit.mu_series[fit.steady],
        "-",
        lw=0.8,
        color="C0",
        label="steady sliding",
    )
    ax.axhline(fit.mu, color="C3", label=f"μ = {fit.mu:.3g} ± {fit.mu_sd:.2g}")
    ax.axhspan(fit.mu - fit.mu_sd, fit.mu + fit.mu_sd, color="C3", alpha=0.15)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("μ")
    ax.legend(fontsize="small", frameon=False)
    return ax


def plot_modulus_map(table: pd.DataFrame, ax=None, *, title: str | None = None):
    """Young's modulus of each curve of an AFM force map, on the map grid.

    Parameters
    ----------
    table : pandas.DataFrame
        From :func:`clogkit.rheo.afm.fit_afm_curves`. With grid indices, E is drawn as an
        image over the measured index range (pixels not measured or not fitted blank);
        without them, E against the curve index.
    ax : matplotlib.axes.Axes, optional
    title : str, optional

    Returns
    -------
    matplotlib.axes.Axes
    """
    from clogkit.rheo.afm import modulus_grid

    if ax is None:
        import matplotlib.pyplot as plt

        _fig, ax = plt.subplots(figsize=(5.5, 4.0), layout="constrained")
    scale, unit = si_scale(table["E"], "Pa")
    gridded = (
        len(table) and (table["grid_index_x"] >= 0).all() and (table["grid_index_y"] >= 0).all()
    )
    if gridded:
        grid, (x0, y0) = modulus_grid(table)
        image = ax.imshow(
            grid / scale,
            origin="lower",
            extent=(x0 - 0.5, x0 + grid.shape[1] - 0.5, y0 - 0.5, y0 + grid.shape[0] - 0.5),
            cmap="viridis",
            interpolation="nearest",
        )
        ax.figure.colorbar(image, ax=ax, label=f"E ({unit})", shrink=0.8)
        ax.xaxis.get_major_locator().set_params(integer=True)
        ax.yaxis.get_major_locator().set_params(integer=True)
        ax.set_xlabel("grid index x")
        ax.set_ylabel("grid index y")
    else:
        ax.errorbar(table["curve"], table["E"] / scale, yerr=table["E_err"] / scale, fmt="o")
        ax.set_xlabel("curve")
        ax.set_ylabel(f"E ({unit})")
    fitted = int(table["E"].notna().sum())
    ax.set_title(title or f"Hertz E per curve ({fitted} of {len(table)} fitted)", fontsize="small")
    return ax
