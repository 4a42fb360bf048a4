"""Figures: P_clog against w/d, the softness collapse, speeds of a run, contact forces.

Every function draws on the matplotlib ``Axes`` it is given (or on a new figure when
``ax`` is None), returns that Axes and never calls ``show()``. matplotlib is imported
inside the functions, so importing this module costs nothing.

=========================  ====================================================  ========
function                   draws                                                 paper
=========================  ====================================================  ========
:func:`plot_pclog`         P_clog vs w/d per series, error bars, fitted curves   Fig. 3
:func:`plot_collapse`      w/d at P_clog = 1/2 against δ/d (log), hard disks     Fig. 6
:func:`plot_speeds`        max and mean speed in the hopper against time         Fig. 5
:func:`plot_contact_forces` a clogged state, contacts coloured by force/weight   Fig. 1de
=========================  ====================================================  ========
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from clogkit.analysis.pclog import CONDITION_COLUMNS, series_label
from clogkit.analysis.sigmoid import sigmoid
from clogkit.errors import TableError

#: To et al. (2001): w/d at P_clog = 1/2 for 200 smooth steel disks (paper, Fig. 6).
HARD_DISK_W_OVER_D = 3.7


def _new_axes(ax, figsize=(5.0, 3.8)):
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    _, ax = plt.subplots(figsize=figsize, layout="constrained")
    return ax


def _require(df: pd.DataFrame, columns: Sequence[str], what: str) -> None:
    missing = [c for c in columns if c not in df.columns]
    if missing:
        raise TableError(
            f"{what}: missing column{'s' if len(missing) > 1 else ''} {', '.join(missing)}"
        )


def _same(value, other) -> bool:
    if value is None or (isinstance(value, float) and np.isnan(value)):
        return other is None or (isinstance(other, float) and np.isnan(other)) or other is pd.NA
    if isinstance(value, (float, np.floating)) or isinstance(other, (float, np.floating)):
        try:
            return bool(np.isclose(float(value), float(other), rtol=1e-9, atol=0.0))
        except (TypeError, ValueError):
            return False
    return value == other


def _infer_by(pclog: pd.DataFrame) -> list[str]:
    return [c for c in CONDITION_COLUMNS if c in pclog.columns and pclog[c].nunique() > 1]


def plot_pclog(
    pclog: pd.DataFrame,
    fits: pd.DataFrame | None = None,
    *,
    by: Sequence[str] | None = None,
    ax=None,
    errors: str = "ci",
    x_range: tuple[float, float] | None = None,
):
    """P_clog against w/d with error bars and fitted sigmoids, one colour per series.

    Parameters
    ----------
    pclog : pandas.DataFrame
        A P_clog table (:func:`clogkit.analysis.pclog.pclog_table`): ``w_over_d, p_clog``
        and, for ``errors="ci"``, ``p_lo, p_hi``; for ``errors="poisson"``,
        ``p_err_poisson`` (or ``n_clogged, n_trials``).
    fits : pandas.DataFrame, optional
        A fits table; each row whose series matches is drawn as a curve (one line style
        per ``method``).
    by : sequence of str, optional
        Series columns; default: the known condition columns that vary in ``pclog``.
    ax : matplotlib.axes.Axes, optional
    errors : {"ci", "poisson"}
        Confidence interval (``p_lo``, ``p_hi``) or the paper's √n/N "Poisson" bar.
    x_range : (float, float), optional
        w/d range of the curves (default: the data's, padded).

    Returns
    -------
    matplotlib.axes.Axes
    """
    if errors not in ("ci", "poisson"):
        raise ValueError(f"errors must be 'ci' or 'poisson', got {errors!r}")
    _require(pclog, ["w_over_d", "p_clog"], "P_clog table")
    by = _infer_by(pclog) if by is None else list(by)
    ax = _new_axes(ax)
    x_all = pclog["w_over_d"].to_numpy(float)
    pad = 0.05 * (x_all.max() - x_all.min() or 1.0)
    lo, hi = x_range if x_range is not None else (x_all.min() - pad, x_all.max() + pad)
    grid = np.linspace(lo, hi, 400)
    styles = {"ls": "-", "mle": "--"}
    groups = [((), pclog)] if not by else pclog.groupby(by, dropna=False, sort=True)
    for index, (key, sub) in enumerate(groups):
        key = key if isinstance(key, tuple) else (key,)
        condition = dict(zip(by, key))
        colour = f"C{index % 10}"
        x = sub["w_over_d"].to_numpy(float)
        p = sub["p_clog"].to_numpy(float)
        if errors == "ci":
            _require(sub, ["p_lo", "p_hi"], "P_clog table")
            yerr = np.vstack([p - sub["p_lo"].to_numpy(float), sub["p_hi"].to_numpy(float) - p])
        elif "p_err_poisson" in sub.columns:
            yerr = sub["p_err_poisson"].to_numpy(float)
        else:
            yerr = np.sqrt(sub["n_clogged"].to_numpy(float)) / sub["n_trials"].to_numpy(float)
        label = series_label(condition) or "data"
        ax.errorbar(x, p, yerr=yerr, fmt="o", color=colour, capsize=2, ms=4, label=label)
        if fits is None or fits.empty:
            continue
        mine = fits
        for column, value in condition.items():
            if column in mine.columns:
                mine = mine[[_same(value, v) for v in mine[column]]]
        for _, fit in mine.iterrows():
            method = str(fit.get("method", ""))
            ax.plot(
                grid,
                sigmoid(grid, fit["a"], fit["b"]),
                styles.get(method, ":"),
                color=colour,
                lw=1.2,
                label=f"{method} fit: a = {fit['a']:.3g}, b = {fit['b']:.2g}",
            )
    ax.set_xlabel("w/d")
    ax.set_ylabel(r"$P_{\rm clog}$")
    ax.set_ylim(-0.05, 1.08)
    if errors == "ci":
        methods = sorted(set(pclog.get("ci_method", pd.Series(["CI"])).astype(str)))
        levels = sorted(set(pclog.get("ci_level", pd.Series([0.95])).astype(float)))
        shown_levels = ", ".join(f"{100 * v:g}%" for v in levels)
        note = f"error bars: {shown_levels} {', '.join(methods)} interval"
    else:
        note = r"error bars: $\sqrt{n}/N$ (paper's Poisson error)"
    ax.set_title(note, fontsize=8)
    ax.legend(fontsize=7, frameon=False)
    return ax


def _bars(df: pd.DataFrame, column: str) -> np.ndarray | None:
    from clogkit.analysis.collapse import error_bars

    if not {f"{column}_lo", f"{column}_hi"} <= set(df.columns):
        return None
    bars = error_bars(df[column], df[f"{column}_lo"], df[f"{column}_hi"])
    return bars if np.any(bars > 0) else None


def plot_collapse(
    experiments: pd.DataFrame | None,
    simulations: pd.DataFrame | None,
    *,
    quoted: pd.DataFrame | None = None,
    ax=None,
    hard_disk_w_over_d: float | None = HARD_DISK_W_OVER_D,
    experiment_label: str = "experiments",
    simulation_label: str = "simulations",
    quoted_label: str = "paper (quoted fits)",
    note: str | None = None,
):
    """Centre a (w/d at P_clog = 1/2) against softness δ/d on a log axis (Fig. 6 style).

    Parameters
    ----------
    experiments, simulations : pandas.DataFrame or None
        Points or fits tables with ``delta_over_d`` and ``a``; error bars from ``a_lo,
        a_hi`` (y) and ``delta_over_d_lo, delta_over_d_hi`` (x) where present (see
        :func:`clogkit.analysis.collapse.collapse_points`). Experiments are triangles,
        simulations circles, filled.
    quoted : pandas.DataFrame, optional
        Points quoted from elsewhere (e.g. the paper's fits), with a ``kind`` column
        (simulation | experiment): the same markers, open, labelled ``quoted_label``.
    ax : matplotlib.axes.Axes, optional
    hard_disk_w_over_d : float or None
        Hard-disk reference drawn as a horizontal line (default 3.7: To et al. 2001, 200
        smooth steel disks); None for no line.
    experiment_label, simulation_label, quoted_label : str
        Legend entries.
    note : str, optional
        Small text in the corner, e.g. which bubble-model softness convention was used.

    Returns
    -------
    matplotlib.axes.Axes
    """
    ax = _new_axes(ax)
    layers = [
        (experiments, "^", "C3", experiment_label, True),
        (simulations, "o", "C0", simulation_label, True),
    ]
    if quoted is not None and not quoted.empty:
        _require(quoted, ["kind"], "quoted points")
        for kind, marker, colour, what in (
            ("experiment", "^", "C3", "experiments"),
            ("simulation", "o", "C0", "simulations"),
        ):
            sub = quoted[quoted["kind"] == kind]
            layers.append((sub, marker, colour, f"{quoted_label}: {what}", False))
    drawn = 0
    for df, marker, colour, label, filled in layers:
        if df is None or df.empty:
            continue
        _require(df, ["delta_over_d", "a"], f"{label} fits")
        ax.errorbar(
            df["delta_over_d"].to_numpy(float),
            df["a"].to_numpy(float),
            xerr=_bars(df, "delta_over_d"),
            yerr=_bars(df, "a"),
            fmt=marker,
            color=colour,
            mfc=colour if filled else "none",
            ms=6 if filled else 7,
            capsize=2,
            alpha=1.0 if filled else 0.7,
            label=label,
        )
        drawn += 1
    if drawn == 0:
        raise TableError("nothing to plot: no experiment or simulation fits given")
    if hard_disk_w_over_d is not None:
        ax.axhline(
            hard_disk_w_over_d,
            color="0.4",
            ls="--",
            lw=1.0,
            label=f"hard disks (To et al. 2001, 200 steel disks): w/d = {hard_disk_w_over_d:g}",
        )
    ax.set_xscale("log")
    ax.set_xlabel(r"$\delta/d$ (deformation under own weight / diameter)")
    ax.set_ylabel(r"$w/d$ at $P_{\rm clog} = 1/2$")
    ax.legend(fontsize=7, frameon=False, loc="lower left")
    if note:
        ax.set_title(note, fontsize=8)
    return ax


def plot_speeds(
    speeds: pd.DataFrame,
    *,
    ax=None,
    clog_speed: float | None = None,
    show_n_left: bool = True,
):
    """Maximum (blue) and mean (red) speed of the droplets in the hopper against time.

    Parameters
    ----------
    speeds : pandas.DataFrame
        ``t, max_speed, mean_speed`` (simulation units) and optionally ``n_left``.
    ax : matplotlib.axes.Axes, optional
    clog_speed : float, optional
        The clog criterion's speed, drawn as a dotted line.
    show_n_left : bool
        Draw droplets left in the hopper on a second y axis (grey).

    Returns
    -------
    matplotlib.axes.Axes
        The speed axes (log scale); non-positive speeds are not drawn.
    """
    _require(speeds, ["t", "max_speed", "mean_speed"], "speeds table")
    ax = _new_axes(ax)
    t = speeds["t"].to_numpy(float)
    for column, colour, label in (
        ("max_speed", "C0", "max speed"),
        ("mean_speed", "C3", "mean speed"),
    ):
        v = speeds[column].to_numpy(float)
        ax.plot(t, np.where(v > 0, v, np.nan), color=colour, lw=1.0, label=label)
    if clog_speed is not None:
        ax.axhline(clog_speed, color="k", ls=":", lw=1.0, label=f"clog criterion {clog_speed:.2g}")
    ax.set_yscale("log")
    ax.set_xlabel("time (simulation units)")
    ax.set_ylabel("speed of droplets in the hopper")
    handles, labels = ax.get_legend_handles_labels()
    if show_n_left and "n_left" in speeds.columns:
        twin = ax.twinx()
        line = twin.plot(
            t, speeds["n_left"].to_numpy(float), color="0.6", lw=0.8, label="droplets left"
        )
        twin.set_ylabel("droplets left in the hopper", color="0.4")
        twin.set_ylim(bottom=0)
        handles += line
        labels += ["droplets left"]
    ax.legend(handles, labels, fontsize=7, frameon=False, loc="lower left")
    return ax


def plot_contact_forces(
    final: pd.DataFrame,
    contacts: pd.DataFrame,
    hopper,
    *,
    weight: float,
    ax=None,
    max_ratio: float = 8.0,
    cmap: str = "plasma_r",
    colorbar: bool = True,
    show_outside: bool = False,
):
    """A clogged state with contact-force lines coloured by force over one droplet's weight.

    Parameters
    ----------
    final : pandas.DataFrame
        ``particle, x, y, r`` and the flags ``in_hopper``, ``in_arch`` (optional).
    contacts : pandas.DataFrame
        ``x_i, y_i, x_j, y_j, force``: one line per contact from droplet centre to partner
        centre (pair) or to the wall contact point (wall).
    hopper : clogkit.hopper.Hopper
        Geometry, for the walls.
    weight : float
        Reference force, in the units of ``contacts.force``: the paper uses the weight
        ρ g ⟨R⟩² of a droplet of the mean size.
    ax : matplotlib.axes.Axes, optional
    max_ratio : float
        Force ratio at and above which lines are thickest and darkest (paper: 8).
    cmap : str
        Colormap of force/weight (dark purple = strongest with the default).
    colorbar : bool
        Add a colour bar to the figure.
    show_outside : bool
        Also draw droplets that have left the hopper.

    Returns
    -------
    matplotlib.axes.Axes
    """
    from matplotlib.collections import LineCollection, PatchCollection
    from matplotlib.colors import Normalize
    from matplotlib.patches import Circle

    _require(final, ["x", "y", "r"], "final state")
    _require(contacts, ["x_i", "y_i", "x_j", "y_j", "force"], "contacts")
    if not weight > 0:
        raise ValueError(f"weight must be positive, got {weight!r}")
    ax = _new_axes(ax, figsize=(5.0, 4.5))
    shown = final
    if not show_outside and "in_hopper" in final.columns:
        shown = final[final["in_hopper"].astype(bool)]
    in_arch = (
        shown["in_arch"].astype(bool).to_numpy()
        if "in_arch" in shown.columns
        else np.zeros(len(shown), dtype=bool)
    )
    circles = [Circle((x, y), r) for x, y, r in shown[["x", "y", "r"]].to_numpy(float)]
    ax.add_collection(
        PatchCollection(
            circles,
            facecolor=np.where(in_arch, "#ffd9a8", "#dde6f0").tolist(),
            edgecolor=np.where(in_arch, "#d35f00", "0.55").tolist(),
            linewidth=0.6,
            zorder=1,
        )
    )
    segments = hopper.segments
    for x0, y0, x1, y1 in segments:
        ax.plot([x0, x1], [y0, y1], color="k", lw=1.5, zorder=3)
    ratio = contacts["force"].to_numpy(float) / weight
    order = np.argsort(ratio)  # strongest lines drawn last, on top
    lines = np.stack(
        [contacts[["x_i", "y_i"]].to_numpy(float), contacts[["x_j", "y_j"]].to_numpy(float)],
        axis=1,
    )[order]
    ratio = ratio[order]
    norm = Normalize(0.0, max_ratio)
    collection = LineCollection(
        lines,
        array=np.minimum(ratio, max_ratio),
        cmap=cmap,
        norm=norm,
        linewidths=0.4 + 2.6 * np.clip(ratio / max_ratio, 0.0, 1.0),
        zorder=2,
        capstyle="round",
    )
    ax.add_collection(collection)
    if colorbar:
        ax.figure.colorbar(
            collection,
            ax=ax,
            extend="max",
            shrink=0.8,
            label="contact force / weight of a mean droplet",
        )
    if len(shown):
        xy, r = shown[["x", "y"]].to_numpy(float), shown["r"].to_numpy(float)
        x_lo, x_hi = (xy[:, 0] - r).min(), (xy[:, 0] + r).max()
        y_lo, y_hi = (xy[:, 1] - r).min(), (xy[:, 1] + r).max()
    else:
        x_lo = x_hi = hopper.exit_x
        y_lo = y_hi = hopper.exit_y
    (cx0, cy0), (cx1, _) = hopper.exit_corners
    x_lo, x_hi = min(x_lo, cx0), max(x_hi, cx1)
    y_lo = min(y_lo, cy0)
    margin = 0.05 * max(x_hi - x_lo, y_hi - y_lo, hopper.exit_width) + 0.5
    ax.set_xlim(x_lo - margin, x_hi + margin)
    ax.set_ylim(y_lo - margin, y_hi + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    n_arch = int(in_arch.sum())
    ax.set_title(
        f"{len(shown)} droplets in the hopper" + (f", arch of {n_arch}" if n_arch else ""),
        fontsize=9,
    )
    return ax
