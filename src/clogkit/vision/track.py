"""Linking detections into tracks, velocities and the outflow through the exit.

:func:`link` is a predictive nearest-neighbour linker (trackpy's ``link`` with
``predictor`` in spirit, but vectorised with a k-d tree): each track's next position is
predicted from its last velocity, detections within ``search_range`` of a prediction are
candidates, and each frame's assignment is the minimum-total-distance matching
(``scipy.optimize.linear_sum_assignment``) on the small subproblems where candidates
compete. Tracks may skip up to ``memory`` frames. It keeps trackpy's column names, so
``trackpy.link`` can be used on the same table instead.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from clogkit.errors import ParameterError


def link(
    detections: pd.DataFrame,
    search_range: float,
    *,
    memory: int = 2,
    predict: bool = False,
) -> pd.DataFrame:
    """Give every detection a ``particle`` id linking it across frames.

    Parameters
    ----------
    detections : pandas.DataFrame
        With ``frame, x, y`` (px).
    search_range : float
        Largest displacement between linked detections, px (after prediction).
    memory : int
        Frames a particle may go undetected and keep its id.
    predict : bool
        Predict each track's position from its last velocity (helps fast, smooth flow;
        off by default because jittery motion near the exit is better without it).

    Returns
    -------
    pandas.DataFrame
        ``detections`` plus ``particle`` (int), sorted by frame.
    """
    from scipy.optimize import linear_sum_assignment
    from scipy.spatial import cKDTree

    if not search_range > 0:
        raise ParameterError(f"search_range must be positive, got {search_range!r}")
    df = detections.sort_values("frame", kind="stable").reset_index(drop=True)
    ids = np.full(len(df), -1, dtype=np.int64)
    if len(df) == 0:
        out = df.copy()
        out["particle"] = ids
        return out
    frames = df["frame"].to_numpy()
    xy = df[["x", "y"]].to_numpy(dtype=float)
    bounds = np.flatnonzero(np.diff(frames)) + 1
    starts = np.concatenate([[0], bounds])
    ends = np.concatenate([bounds, [len(df)]])
    # active tracks: id, last position, velocity, last frame
    t_id = np.empty(0, dtype=np.int64)
    t_pos = np.empty((0, 2))
    t_vel = np.empty((0, 2))
    t_last = np.empty(0, dtype=np.int64)
    next_id = 0
    for a, b in zip(starts, ends):
        f = int(frames[a])
        pts = xy[a:b]
        alive = f - t_last <= memory + 1
        t_id, t_pos, t_vel, t_last = t_id[alive], t_pos[alive], t_vel[alive], t_last[alive]
        gap = (f - t_last).astype(float)
        pred = t_pos + (t_vel * gap[:, None] if predict else 0.0)
        assigned = np.full(b - a, -1, dtype=np.int64)
        if len(t_id) and len(pts):
            tree = cKDTree(pts)
            cand = tree.query_ball_point(pred, search_range)
            rows, cols = [], []
            for i, js in enumerate(cand):
                for j in js:
                    rows.append(i)
                    cols.append(j)
            if rows:
                rows = np.asarray(rows)
                cols = np.asarray(cols)
                cost = np.hypot(*(pred[rows] - pts[cols]).T)
                # unique candidates both ways: accept directly
                row_count = np.bincount(rows, minlength=len(t_id))
                col_count = np.bincount(cols, minlength=len(pts))
                simple = (row_count[rows] == 1) & (col_count[cols] == 1)
                track_of = np.full(len(pts), -1, dtype=np.int64)
                track_of[cols[simple]] = rows[simple]
                hard = ~simple
                if hard.any():
                    hr, hc, hcost = rows[hard], cols[hard], cost[hard]
                    ur, ri = np.unique(hr, return_inverse=True)
                    uc, ci = np.unique(hc, return_inverse=True)
                    big = 1e6
                    mat = np.full((len(ur), len(uc)), big)
                    mat[ri, ci] = hcost
                    r_idx, c_idx = linear_sum_assignment(mat)
                    okm = mat[r_idx, c_idx] < big
                    track_of[uc[c_idx[okm]]] = ur[r_idx[okm]]
                has = track_of >= 0
                assigned[has] = t_id[track_of[has]]
                # update matched tracks
                k = track_of[has]
                new_pos = pts[has]
                t_vel[k] = (new_pos - t_pos[k]) / gap[k][:, None]
                t_pos[k] = new_pos
                t_last[k] = f
        new = assigned < 0
        n_new = int(new.sum())
        if n_new:
            assigned[new] = np.arange(next_id, next_id + n_new)
            t_id = np.concatenate([t_id, assigned[new]])
            t_pos = np.concatenate([t_pos, pts[new]])
            t_vel = np.concatenate([t_vel, np.zeros((n_new, 2))])
            t_last = np.concatenate([t_last, np.full(n_new, f)])
            next_id += n_new
        ids[a:b] = assigned
    out = df.copy()
    out["particle"] = ids
    return out


def velocities(tracks: pd.DataFrame) -> pd.DataFrame:
    """Add ``vx, vy`` (px per frame): central differences along each track.

    Ends of tracks use one-sided differences; single-frame tracks get NaN.
    """
    df = tracks.sort_values(["particle", "frame"], kind="stable").reset_index(drop=True)
    p = df["particle"].to_numpy()
    f = df["frame"].to_numpy().astype(float)
    vx = np.full(len(df), np.nan)
    vy = np.full(len(df), np.nan)
    if len(df) > 1:
        same_next = np.r_[p[1:] == p[:-1], False]
        same_prev = np.r_[False, p[1:] == p[:-1]]
        x = df["x"].to_numpy()
        y = df["y"].to_numpy()
        nxt = np.r_[np.arange(1, len(df)), len(df) - 1]
        prv = np.r_[0, np.arange(0, len(df) - 1)]
        i_hi = np.where(same_next, nxt, np.arange(len(df)))
        i_lo = np.where(same_prev, prv, np.arange(len(df)))
        dt = f[i_hi] - f[i_lo]
        with np.errstate(invalid="ignore", divide="ignore"):
            vx = np.where(dt > 0, (x[i_hi] - x[i_lo]) / dt, np.nan)
            vy = np.where(dt > 0, (y[i_hi] - y[i_lo]) / dt, np.nan)
    df["vx"] = vx
    df["vy"] = vy
    return df.sort_values(["frame", "particle"], kind="stable").reset_index(drop=True)


def exit_crossings(tracks: pd.DataFrame, pixel_frame) -> pd.DataFrame:
    """Frames at which tracks cross the exit line downstream.

    Returns
    -------
    pandas.DataFrame
        ``particle, frame`` (the first frame seen downstream) for every crossing.
    """
    if len(tracks) == 0:
        return pd.DataFrame(
            {"particle": pd.Series(dtype="int64"), "frame": pd.Series(dtype="int64")}
        )
    hxy = pixel_frame.from_pixels(tracks[["x", "y"]].to_numpy())
    df = pd.DataFrame(
        {
            "particle": tracks["particle"].to_numpy(),
            "frame": tracks["frame"].to_numpy(),
            "up": hxy[:, 1] > 0,
        }
    )
    df = df.sort_values(["particle", "frame"], kind="stable")
    prev_up = df.groupby("particle")["up"].shift(1)
    crossed = (prev_up == True) & (~df["up"])  # noqa: E712 - shift gives object dtype
    return df.loc[crossed, ["particle", "frame"]].reset_index(drop=True)
