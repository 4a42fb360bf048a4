"""Scoreboard of the auto look on the synthetic photographs (:mod:`clogkit.artificial.photos`).

Not a timing: each case is one synthetic photograph with exact truth, detected with
``clogkit.vision.detect.locate(image)`` (no hint) and scored by
:func:`clogkit.artificial.score_detections` (particles whose whole disk is in the
frame count; centre error as a fraction of d, d error of the matched mean).

    python benchmarks/photo_world.py            # every case, a Markdown table
    python benchmarks/photo_world.py foam_d60   # cases whose name starts so
"""

from __future__ import annotations

import sys
import time

from clogkit.artificial import fully_in_view, photos, score_detections
from clogkit.vision.detect import locate

#: name -> (generator, keyword arguments). All synthetic.
CASES = {
    "foam_d60": (photos.wet_foam, dict(diameter=60.0, spread=0.3, film=3.0, seed=11)),
    "foam_d24_jpeg": (
        photos.wet_foam,
        dict(diameter=24.0, spread=0.25, film=1.5, jpeg_quality=80, seed=12),
    ),
    "vapour_bubbles_d40": (photos.backlit_spheres, dict(diameter=40.0, seed=13)),
    "oil_droplets_d40": (photos.backlit_spheres, dict(diameter=40.0, n_inside=1.47, seed=14)),
    "oil_droplets_d12": (
        photos.backlit_spheres,
        dict(shape=(600, 800), diameter=12.0, n_inside=1.47, seed=15),
    ),
    "vapour_bubbles_d150_4MP": (
        photos.backlit_spheres,
        dict(shape=(1500, 2000), diameter=150.0, spread=0.2, seed=16),
    ),
    "metal_bright_d30": (photos.metal_spheres, dict(diameter=30.0, seed=17)),
    "metal_dark_d30": (photos.metal_spheres, dict(diameter=30.0, background="dark", seed=18)),
    "beads_absorbing_bidisperse": (
        photos.dyed_beads,
        dict(diameter=30.0, ratio=2.0, dim=0.25, seed=19),
    ),
    "beads_fluorescent_bidisperse": (
        photos.dyed_beads,
        dict(diameter=30.0, ratio=2.0, dim=0.25, mode="fluorescent", seed=20),
    ),
    "beads_colour_vignette_jpeg": (
        photos.dyed_beads,
        dict(diameter=30.0, ratio=1.6, colour=True, vignetting=0.4, jpeg_quality=70, seed=21),
    ),
}


def score(name: str) -> dict:
    """Render case ``name``, detect and score; the scores plus ``kind``-wise recall."""
    gen, kw = CASES[name]
    p = gen(**kw)
    found = locate(p.image)
    s = score_detections(found, p.truth, shape=p.image.shape[:2])
    inview = p.truth[fully_in_view(p.truth, p.image.shape[:2])]
    n_kind = inview["kind"].value_counts()
    missed = s["missed"]["kind"].value_counts()
    s["by_kind"] = {k: 1.0 - missed.get(k, 0) / n for k, n in sorted(n_kind.items())}
    s["name"] = name
    s["mp"] = p.image.shape[0] * p.image.shape[1] / 1e6
    return s


def main(argv: list[str]) -> None:
    names = [n for n in CASES if not argv or any(n.startswith(a) for a in argv)]
    print(
        "| case (synthetic) | MP | n truth | recall | precision | centre / d | d error "
        "| recall by kind |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name in names:
        t0 = time.perf_counter()
        s = score(name)
        print(
            f"| {name} | {s['mp']:.2f} | {s['n_truth']} | {s['recall']:.3f} | "
            f"{s['precision']:.3f} | {s['centre_error']:.3f} | {100 * s['d_error']:+.1f} % | "
            + (
                ", ".join(f"{k} {v:.3f}" for k, v in s["by_kind"].items())
                if len(s["by_kind"]) > 1
                else ""
            )
            + f" | <!-- {time.perf_counter() - t0:.1f} s -->",
            flush=True,
        )


if __name__ == "__main__":
    main(sys.argv[1:])
