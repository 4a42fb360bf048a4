"""Detection + tracking benchmark: clogkit vs a plain trackpy locate + link baseline.

1024×1024 emulsion-look frames with ~800 dense droplets (known truth), drifting by a
known displacement per frame. Prints frames per second (one core) of both pipelines on
the same frames and their accuracies: recall, precision, median centre error (in
diameters), mean-diameter error (clogkit only: trackpy gives no radius) and the fraction
of correct frame-to-frame links. Then the same for the default ``auto`` look (detection
only, calibrated on the first frame outside the timed loop, issue #13's video target:
>= 10 frames/s per core at 1 MP).

A second part (issue #13) times single-image detection on a synthetic (clearly labelled)
21-megapixel photograph, 5616x3744 px, of ~300 polydisperse disks (d 150-250 px, bright on
a darker, unevenly lit background, noise, blur): megapixels per second (one core; after a
first detection on a corner of the frame has loaded the libraries and compiled kernels,
as a video's calibration frame does) of clogkit's ``auto`` look (no hint, and with the
true diameter range) and of OpenCV's ``HoughCircles`` given the true radius range, with
both accuracies from :func:`clogkit.artificial.score_detections`.

Run: ``python benchmarks/bench_detection.py [--frames 12] [--skip-video] [--skip-large]``
"""

from __future__ import annotations

import argparse
import os
import time
import warnings

import numpy as np
import pandas as pd


def make_frames(n_frames: int, seed: int = 0):
    from clogkit.artificial import draw_frame, synthetic_frame, truth_table

    sf = synthetic_frame(
        (1024, 1024),
        material="emulsion",
        diameter=29.0,
        seed=seed,
        noise=0.03,
        blur=1.2,
        fill=0.97,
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
                material="emulsion",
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
    """Mean recall and precision over the frames, median centre error (in d), and, for
    tracked detections, how often a true particle keeps its track from frame to frame:
    each frame scored by :func:`clogkit.artificial.score_detections` (reach 0.25 d, the
    truth's ``in_view`` particles; ``d`` is kept for the callers)."""
    from clogkit.artificial import score_detections

    rec, prec, cerr, links = [], [], [], []
    for f, t in truth.groupby("frame"):
        g = found[found["frame"] == f]
        s = score_detections(g, t, reach=0.25)
        rec.append(s["recall"])
        if len(g) == 0:
            continue
        prec.append(s["precision"])
        cerr.append(s["centre_error"])
        if "particle" in g.columns and len(s["pairs"]):
            pairs = s["pairs"]
            links.append(
                pd.DataFrame(
                    {
                        "true_id": t.loc[pairs["truth"], "true_id"].to_numpy(),
                        "particle": g.loc[pairs["found"], "particle"].to_numpy(),
                        "frame": f,
                    }
                )
            )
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


def run_auto(frames):
    """The default ``auto`` look on the same frames: calibrated once on the first frame
    (its whole radius range; outside the timed loop), then each frame searched over the
    per-video radius range the calibration found."""
    from clogkit.vision.detect import Detector

    det = Detector(look="auto")
    det.calibrate(frames[0])
    t0, c0 = time.perf_counter(), time.process_time()
    found = pd.concat([det(f, frame=i) for i, f in enumerate(frames)], ignore_index=True)
    return found, time.perf_counter() - t0, time.process_time() - c0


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


def large_frame(seed: int = 0, shape=(3744, 5616), d_range=(150.0, 250.0)):
    """Synthetic 21 MP photograph of non-overlapping disks and its truth (x, y, r px)."""
    import cv2

    rng = np.random.default_rng(seed)
    h, w = shape
    xs, ys, rs = [], [], []
    for _ in range(20000):
        r = rng.uniform(*d_range) / 2.0
        x, y = rng.uniform(-0.3 * r, w + 0.3 * r), rng.uniform(-0.3 * r, h + 0.3 * r)
        if xs:
            dd = np.hypot(np.asarray(xs) - x, np.asarray(ys) - y) - np.asarray(rs) - r
            if dd.min() < 4.0:
                continue
        xs.append(x)
        ys.append(y)
        rs.append(r)
        if len(xs) >= 300:
            break
    yy, xx = np.mgrid[0:h:8, 0:w:8]
    light = 1.0 + 0.25 * (xx / w) - 0.15 * ((yy - h / 2) / h) ** 2
    light = cv2.resize(light.astype(np.float32), (w, h), interpolation=cv2.INTER_LINEAR)
    img = np.full((h, w), 60.0, np.float32)
    shift = 4
    for x, y, r in zip(xs, ys, rs):
        level = float(rng.uniform(150, 220))
        cv2.circle(
            img,
            (int(round(x * 2**shift)), int(round(y * 2**shift))),
            int(round(r * 2**shift)),
            level,
            -1,
            cv2.LINE_AA,
            shift,
        )
    img = cv2.GaussianBlur(img * light, (0, 0), 1.5)
    img += rng.normal(0, 6.0, img.shape).astype(np.float32)
    truth = pd.DataFrame({"x": xs, "y": ys, "r": rs})
    return np.clip(img, 0, 255).astype(np.uint8), truth


def run_large():
    import cv2

    from clogkit.artificial import score_detections, summary_line
    from clogkit.vision.detect import locate

    img, truth = large_frame()
    mp = img.size / 1e6
    d_lo, d_hi = 150.0, 250.0
    print(
        f"\nsynthetic photograph {img.shape[1]}x{img.shape[0]} ({mp:.1f} MP), {len(truth)} disks"
    )
    # a process's first detection also imports the libraries the detector uses and loads
    # its compiled kernels (once per process, a second or two): paid here, on a 1 MP
    # corner of the frame, so that the rows below are the per-frame cost
    c0 = time.process_time()
    locate(np.ascontiguousarray(img[:1024, :1024]))
    print(
        f"first detection in this process (1 MP corner, not timed below): CPU "
        f"{time.process_time() - c0:.1f} s"
    )
    rows = []
    for name, kwargs in (
        ("clogkit auto", {}),
        ("clogkit auto, d 150-250", {"diameter": (d_lo, d_hi)}),
    ):
        t0, c0 = time.perf_counter(), time.process_time()
        found = locate(img, **kwargs)
        dt, cpu = time.perf_counter() - t0, time.process_time() - c0
        rows.append((name, dt, cpu, score_detections(found, truth, shape=img.shape)))
    t0, c0 = time.perf_counter(), time.process_time()
    circles = cv2.HoughCircles(
        img,
        cv2.HOUGH_GRADIENT,
        dp=1,
        minDist=d_lo / 2,
        param1=100,
        param2=30,
        minRadius=int(d_lo / 2),
        maxRadius=int(d_hi / 2),
    )
    dt, cpu = time.perf_counter() - t0, time.process_time() - c0
    c = np.zeros((0, 3)) if circles is None else circles[0]
    h, w = img.shape
    hough = pd.DataFrame({"x": c[:, 0], "y": c[:, 1], "r": c[:, 2]})
    hough["edge"] = (
        (hough.x - hough.r < 0)
        | (hough.y - hough.r < 0)
        | (hough.x + hough.r > w - 1)
        | (hough.y + hough.r > h - 1)
    )
    rows.append(
        ("cv2.HoughCircles, r 75-125", dt, cpu, score_detections(hough, truth, shape=img.shape))
    )
    # wall-clock and CPU time of this one process (one thread): on a shared machine the
    # CPU time is the per-core cost
    for name, dt, cpu, sc in rows:
        print(
            f"{name:28s}: {mp / dt:6.2f} MP/s ({dt:.1f} s; CPU {cpu:.1f} s, {mp / cpu:.2f} MP/s)  "
            + summary_line("", sc)[2:]
        )
    print(
        f"speed ratio clogkit auto / HoughCircles: {rows[2][1] / rows[0][1]:.2f} "
        f"(CPU time: {rows[2][2] / rows[0][2]:.2f})"
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=12)
    parser.add_argument("--skip-video", action="store_true")
    parser.add_argument("--skip-large", action="store_true")
    args = parser.parse_args()
    os.environ.setdefault("NUMBA_NUM_THREADS", "1")
    import cv2

    cv2.setNumThreads(1)
    if not args.skip_video:
        run_video(args.frames)
    if not args.skip_large:
        run_large()


def run_video(n_frames):
    frames, truth, _ = make_frames(n_frames)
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
    auto, t_auto, cpu_auto = run_auto(frames)
    acc_auto = accuracy(auto, truth, d)
    acc_auto["d_error"] = float(2 * auto[~auto["edge"]]["r"].mean() / true_d - 1)
    fps_ck, fps_tp, fps_auto = (len(frames) / t for t in (t_ck, t_tp, t_auto))
    for name, fps, acc in (
        ("clogkit", fps_ck, acc_ck),
        ("trackpy", fps_tp, acc_tp),
        ("auto", fps_auto, acc_auto),
    ):
        scores = "  ".join(f"{k}={v:.4f}" for k, v in acc.items())
        print(f"{name:8s}: {fps:6.1f} frames/s  {scores}")
    print(f"speed ratio clogkit/trackpy: {fps_ck / fps_tp:.2f}")
    print(
        f"speed ratio auto look/trackpy: {fps_auto / fps_tp:.2f} "
        f"(auto look CPU time: {len(frames) / cpu_auto:.1f} frames per CPU-s)"
    )


if __name__ == "__main__":
    main()
