"""Background median over frames (the hopper fit's static image): clogkit's kernel against
NumPy's ``np.nanmedian`` in the same process.

The hopper is fitted to the per-pixel median of up to 31 frames in which every detected
particle is masked out (nan): :func:`clogkit.vision.hopper_fit.masked_static_image`.
NumPy takes its masked-array sort path for such short columns. This times both on the
same synthetic (random) stack of 31 frames, with a given fraction of the pixels masked,
checks that they give the same float32 values, and prints the speed-up.

Run: ``python benchmarks/bench_background.py [--size 960x1280] [--colour] [--masked 0.3]``
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np


def _best_of(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None) -> int:
    from clogkit.vision.kernels import frame_nanmedian

    def _frame_median(st):
        return frame_nanmedian(st.reshape(len(st), -1)).reshape(st.shape[1:])

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", default="960x1280", help="frame size HxW, px")
    ap.add_argument("--colour", action="store_true", help="three channels per pixel")
    ap.add_argument("--frames", type=int, default=31)
    ap.add_argument("--masked", type=float, default=0.3, help="fraction of nan pixels")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args(argv)
    h, w = (int(v) for v in args.size.lower().split("x"))
    shape = (args.frames, h, w) + ((3,) if args.colour else ())
    rng = np.random.default_rng(0)
    stack = np.round(rng.uniform(0, 255, size=shape)).astype(np.float32)  # 8-bit levels
    stack[rng.random(shape) < args.masked] = np.nan
    _frame_median(stack[:, :8, :8])  # compile (or load) the kernel outside the timing

    def numpy_median():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-nan pixels
            return np.nanmedian(stack, axis=0)

    same = np.array_equal(_frame_median(stack), numpy_median(), equal_nan=True)
    t_numpy = _best_of(numpy_median, args.repeats)
    t_kernel = _best_of(lambda: _frame_median(stack), args.repeats)
    mp = h * w / 1e6
    print(
        f"{args.frames} frames of {h}x{w}{'x3' if args.colour else ''} ({mp:.2f} MP), "
        f"{args.masked:.0%} masked"
    )
    print(f"np.nanmedian   {t_numpy:7.2f} s")
    print(f"frame_nanmedian {t_kernel:6.2f} s   ({t_numpy / t_kernel:.1f}x, same values: {same})")
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
