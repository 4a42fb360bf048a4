"""Benchmark of the bubble-model kernel against a naive O(N^2) NumPy version.

Run: ``python benchmarks/bench_simulator.py [--quick]``

1. Builds a dense pile from a real run: 800 droplets at g/F0 = 0.01 and w/d = 0.5 (it
   clogs at once behind a one-droplet plug; stopped with the ``arch`` rule), and reports
   its contacts per droplet.
2. Times the clogkit kernel (``clogkit.sim.kernels.advance``: whole RK4 loop compiled,
   Verlet list with a skin built through a cell grid) and the naive NumPy version of the
   same forces (``clogkit.sim.reference.rk4_step``) on that state, in this process, and
   prints particle-RK4-steps per second of each and their ratio.
3. Times the kernel on 1, 4 and 16 copies of that hopper side by side (N = 800, 3200,
   12800 droplets; each copy keeps its own walls), to show the cost per particle-step
   stays flat as N grows.

Everything runs on one core (numba without parallel loops).
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def settled_pile(n: int = 800, g: float = 0.01, seed: int = 0):
    """Final state of a real run that clogged at once: arrays and the hopper."""
    from clogkit.sim.model import SimParams
    from clogkit.sim.run import run_simulation

    params = SimParams(g=g, w_over_d=0.5, n=n, seed=seed, stop="arch")
    t0 = time.perf_counter()
    res = run_simulation(params)
    elapsed = time.perf_counter() - t0
    keep = res.final["in_hopper"].to_numpy()
    fin = res.final[keep]
    pairs = int((res.contacts["kind"] == "pair").sum())
    walls = int((res.contacts["kind"] == "wall").sum())
    print(
        f"pile: run g/F0={g:g}, w/d=0.5, N={n}, seed={seed}: {res.trial_row['outcome']} "
        f"({res.info['stop_reason']}) after t={res.trial_row['t_end']:.0f}, "
        f"{len(fin)} droplets left, {2 * pairs / len(fin):.2f} droplet contacts per droplet "
        f"(+{walls} wall contacts); run took {elapsed:.1f} s"
    )
    return (
        fin["x"].to_numpy(),
        fin["y"].to_numpy(),
        fin["r"].to_numpy(),
        fin["vx"].to_numpy(),
        fin["vy"].to_numpy(),
        res.hopper,
        params,
    )


def tile(x, y, r, vx, vy, hopper, copies: int):
    """``copies`` copies of the hopper and its pile side by side (no contact between them)."""
    segs = hopper.segments
    normals = hopper.inward_normals
    width = segs[:, [0, 2]].max() - segs[:, [0, 2]].min() + 10.0
    shifts = np.arange(copies) * width
    xs = np.concatenate([x + s for s in shifts])
    tiled_segs = np.concatenate([segs + np.array([s, 0.0, s, 0.0]) for s in shifts])
    return (
        xs,
        np.tile(y, copies),
        np.tile(r, copies),
        np.tile(vx, copies),
        np.tile(vy, copies),
        np.ascontiguousarray(tiled_segs),
        np.tile(normals, (copies, 1)),
    )


def time_kernel(x, y, r, vx, vy, segs, normals, params, steps: int, repeats: int = 3) -> float:
    """Best particle-RK4-steps per second of the kernel over ``repeats`` runs."""
    from clogkit.sim import kernels

    best = 0.0
    for _ in range(repeats):
        state = [a.copy() for a in (x, y, vx, vy)]
        alive = np.ones(len(x), dtype=np.bool_)
        log = np.empty((2, 4))
        t0 = time.perf_counter()
        _, done, _, _, _ = kernels.advance(
            state[0],
            state[1],
            r,
            state[2],
            state[3],
            alive,
            segs,
            normals,
            kernels.WALL_CORNER,
            params.f0,
            -params.rho * params.g,
            params.b,
            params.c,
            params.time_step,
            0.0,
            True,
            steps,
            0.0,
            0.3,
            steps + 1,
            0,
            log,
        )
        elapsed = time.perf_counter() - t0
        best = max(best, alive.sum() * done / elapsed)
    return best


def time_naive(x, y, r, vx, vy, segs, normals, params, steps: int) -> float:
    """Particle-RK4-steps per second of the naive NumPy version."""
    from clogkit.sim.reference import rk4_step

    model = {
        "wall_mode": "corner",
        "f0": params.f0,
        "gravity": -params.rho * params.g,
        "b": params.b,
        "c": params.c,
    }
    t0 = time.perf_counter()
    for _ in range(steps):
        x, y, vx, vy = rk4_step(x, y, r, vx, vy, segs, normals, params.time_step, **model)
    return len(x) * steps / (time.perf_counter() - t0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    args = parser.parse_args()
    steps = 2000 if args.quick else 20000
    naive_steps = 5 if args.quick else 30

    x, y, r, vx, vy, hopper, params = settled_pile()
    segs, normals = hopper.segments, hopper.inward_normals
    time_kernel(x, y, r, vx, vy, segs, normals, params, 10, repeats=1)  # compile/warm up
    kernel_rate = time_kernel(x, y, r, vx, vy, segs, normals, params, steps)
    naive_rate = time_naive(x, y, r, vx, vy, segs, normals, params, naive_steps)
    print(f"clogkit kernel : {kernel_rate / 1e6:8.2f} M particle-RK4-steps/s (N={len(x)})")
    print(f"naive NumPy    : {naive_rate / 1e6:8.4f} M particle-RK4-steps/s (O(N^2))")
    print(f"ratio          : {kernel_rate / naive_rate:8.0f} x")

    print("scaling (copies of the pile side by side, each in its own hopper):")
    base = None
    for copies in (1, 4, 16):
        tiled = tile(x, y, r, vx, vy, hopper, copies)
        n = len(tiled[0])
        rate = time_kernel(*tiled[:5], tiled[5], tiled[6], params, max(200, steps // copies))
        base = base or rate
        print(
            f"  N = {n:6d}: {rate / 1e6:6.2f} M particle-RK4-steps/s "
            f"({1e9 / rate:5.0f} ns per particle-step, {base / rate:4.2f}x the N=800 cost)"
        )


if __name__ == "__main__":
    main()
