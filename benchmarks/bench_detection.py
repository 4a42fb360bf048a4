"""Detection + tracking benchmark: clogkit vs a plain trackpy locate + link baseline.

1024×1024 emulsion-look frames with ~800 dense droplets (known truth), drifting by a
known displacement per frame. Prints frames per second (one core) of both pipelines on
the same frames and their accuracies: recall, precision, median centre error (in
diameters), mean-diameter error (clogkit only: trackpy gives no radius) and the fraction
of correct frame-to-frame links.

Run: ``python benchmarks/bench_detection.py [--frames 12]``
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree


def make_frames(n_frames: int, seed: int = 0):
    from clogkit.artificial import draw_frame, synthetic_frame, truth_table

    sf = synthetic_frame(
        (1024, 1024), look="emulsion", diameter=29.0, seed=seed, noise=0.03, blur=1.2, fill=0.97
    )
    rng = np.random.default_rng(seed)
    truth = sf.truth.reset_index(drop=True)
    frames, truths = [], []
    for f in range(n_frames):
        # the pile creeps toward the exit by ~0.1 d per frame, with jitter
        x = truth["x"].to_numpy() + rng.normal(0, 0.3, len(truth))
        y = truth["y"].to_numpy() - 3.0 * f + rng.normal(0, 0.3, len(truth))
        frames.append(
            draw_frame(
                x,
                y,
                truth["r"].to_numpy(),
                (1024, 1024),
                look="emulsion",
                hopper=sf.hopper,
                pixel_frame=sf.pixel_frame,
                noise=0.03,
                blur=1.2,
                seed=seed + f,
            )
        )
        # fully in view in this frame: drifting moves some into the frame edge or a wall
        flags = truth_table(x, y, truth["r"].to_numpy(), (1024, 1024), sf.hopper, sf.pixel_frame)
        truths.append(
            pd.DataFrame(
                {
                    "frame": f,
                    "true_id": np.arange(len(truth)),
                    "x": x,
                    "y": y,
                    "r": truth["r"],
                    "in_view": flags["in_view"].to_numpy(),
                }
            )
        )
    return frames, pd.concat(truths, ignore_index=True), sf


def accuracy(found: pd.DataFrame, truth: pd.DataFrame, d: float) -> dict:
    rec, prec, cerr, links = [], [], [], []
    for f, t in truth.groupby("frame"):
        g = found[found["frame"] == f]
        tv = t[t["in_view"]]
        if len(g) == 0:
            rec.append(0.0)
            continue
        tree = cKDTree(g[["x", "y"]].to_numpy())
        dist, idx = tree.query(tv[["x", "y"]].to_numpy(), distance_upper_bound=0.25 * d)
        ok = np.isfinite(dist)
        rec.append(ok.mean())
        cerr.append(np.median(dist[ok]) / d)
        d2, _ = cKDTree(t[["x", "y"]].to_numpy()).query(
            g[["x", "y"]].to_numpy(), distance_upper_bound=0.25 * d
        )
        inside = (
            (g["x"] > 1.5 * d)
            & (g["x"] < 1024 - 1.5 * d)
            & (g["y"] > 1.5 * d)
            & (g["y"] < 1024 - 1.5 * d)
        ).to_numpy()
        prec.append(np.isfinite(d2)[inside].mean())
        if "particle" in g.columns:
            m = pd.DataFrame(
                {
                    "true_id": tv["true_id"].to_numpy()[ok],
                    "particle": g["particle"].to_numpy()[idx[ok]],
                    "frame": f,
                }
            )
            links.append(m)
    out = {
        "recall": float(np.mean(rec)),
        "precision": float(np.mean(prec)),
        "centre_err_d": float(np.median(cerr)),
    }
    if links:
        m = pd.concat(links).sort_values(["true_id", "frame"])
        same_true = m["true_id"].to_numpy()[1:] == m["true_id"].to_numpy()[:-1]
        same_track = m["particle"].to_numpy()[1:] == m["particle"].to_numpy()[:-1]
        out["link_accuracy"] = float(same_track[same_true].mean())
    return out


def run_clogkit(frames):
    from clogkit.vision.detect import Detector
    from clogkit.vision.track import link

    det = Detector(look="ring")
    det.calibrate(frames[0])  # once per video, outside the timed loop
    t0 = time.perf_counter()
    found = pd.concat([det(f, frame=i) for i, f in enumerate(frames)], ignore_index=True)
    tracks = link(found, 0.6 * det.settings.diameter)
    return tracks, time.perf_counter() - t0, det.settings.diameter


def run_trackpy(frames, diameter):
    import trackpy as tp

    tp.quiet()
    size = int(diameter * 0.8) | 1  # trackpy wants an odd feature size
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        found = tp.batch(frames, size, minmass=None, separation=0.8 * diameter, processes=1)
        tracks = tp.link(found, 0.6 * diameter, memory=2)
    return tracks, time.perf_counter() - t0


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=12)
    args = parser.parse_args()
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    import cv2

    cv2.setNumThreads(1)
    frames, truth, _ = make_frames(args.frames)
    d = 2 * truth["r"].mean()
    print(
        f"{len(frames)} frames 1024x1024, {len(truth) // len(frames)} particles per frame "
        f"({int(truth[truth.frame == 0].in_view.sum())} fully in view), d = {d:.1f} px"
    )
    tracks, t_ck, d_est = run_clogkit(frames)
    acc_ck = accuracy(tracks, truth, d)
    sized = tracks[~tracks["edge"]]
    true_d = 2 * truth[truth.in_view]["r"].mean()
    acc_ck["d_error"] = float(2 * sized["r"].mean() / true_d - 1)
    tp_tracks, t_tp = run_trackpy(frames, d_est)
    acc_tp = accuracy(tp_tracks, truth, d)
    fps_ck, fps_tp = len(frames) / t_ck, len(frames) / t_tp
    for name, fps, acc in (("clogkit", fps_ck, acc_ck), ("trackpy", fps_tp, acc_tp)):
        scores = "  ".join(f"{k}={v:.4f}" for k, v in acc.items())
        print(f"{name:8s}: {fps:6.1f} frames/s  {scores}")
    print(f"speed ratio clogkit/trackpy: {fps_ck / fps_tp:.2f}")


if __name__ == "__main__":
    main()
