"""Synthetic hopper frames and trial videos with known truth, for testing the analysis.

In the spirit of trackpy's ``artificial`` module: draw what the lab's camera would see,
keep the truth beside it, and let the tests (and anyone tuning the detector) compare.
The particle motion here is a cheap kinematic model (gravity steps plus overlap
projection), not the bubble model of the simulator's renderer (:mod:`clogkit.sim.render`),
and the painting code is its own; the camera is shared: every synthetic image of this
package (but :mod:`~clogkit.artificial.hopper_world`'s) and of the renderer is exposed by
the one camera model, :mod:`clogkit.artificial.camera`.

Two materials, after the paper's two experiments:

``"emulsion"``
    grey-scale, back-lit oil droplets: a bright disk with a dark rim on a grey
    background, the parafilm spacer that forms the hopper walls darker still; droplets
    rise, so the flow goes **up** the image.
``"hydrogel"``
    colour (RGB): green translucent beads, darker at their edge, on a light background,
    acrylic hopper blocks grey-blue; flow **down** the image.

Both take the camera's ``noise`` (read noise, Gaussian, a fraction of the full intensity
range), ``blur`` (Gaussian sigma, px) and ``illumination`` (relative amplitude of a
linear brightness gradient, with half as much corner vignetting:
:meth:`~clogkit.artificial.camera.Camera.from_illumination`).

Modules: :mod:`~clogkit.artificial.geometry` (the hopper in the image, arches),
:mod:`~clogkit.artificial.packing` (settled piles, overlap projection),
:mod:`~clogkit.artificial.frames` (painting and truth of stills),
:mod:`~clogkit.artificial.videos` (trial videos), :mod:`~clogkit.artificial.scoring`
(detections against truth), whose public names are importable from here;
:mod:`~clogkit.artificial.camera` (the camera model), :mod:`~clogkit.artificial.photos`
(still photographs of other labs' looks) and :mod:`~clogkit.artificial.hopper_world` (a
second, independent hopper world).

Geometry: a :class:`clogkit.hopper.Hopper` in pixel lengths (exit centre at the
hopper-frame origin, ``y`` upstream), inclined walls that run to near the image sides and
vertical box walls above them, and the :class:`clogkit.hopper.PixelFrame` that maps it
into the image. The *walls* are everything upstream of the exit line and outside
the chamber; downstream of the exit line the view is open (where drained particles fall).

Coordinates of the truth tables are image pixels (x right, y down), pixel centres at
integer coordinates, like trackpy.

Examples
--------
>>> from clogkit.artificial import synthetic_frame
>>> sf = synthetic_frame((256, 256), material="hydrogel", diameter=24.0, seed=1)
>>> sf.image.shape, sf.image.dtype.name
((256, 256, 3), 'uint8')
>>> bool(sf.truth["in_view"].sum() > 20)
True
"""

from __future__ import annotations

from clogkit.artificial.frames import (
    SyntheticFrame,
    draw_frame,
    scatter_frame,
    synthetic_frame,
    truth_table,
)
from clogkit.artificial.geometry import (
    arch_positions,
    default_flow,
    default_polydispersity,
    make_hopper,
)
from clogkit.artificial.packing import pack_disks

# the one scorer of detections against this package's truth (see scoring.py)
from clogkit.artificial.scoring import fully_in_view, score_detections, summary_line
from clogkit.artificial.videos import SyntheticVideo, synthetic_video

__all__ = [
    "SyntheticFrame",
    "SyntheticVideo",
    "arch_positions",
    "default_flow",
    "default_polydispersity",
    "draw_frame",
    "fully_in_view",
    "make_hopper",
    "pack_disks",
    "scatter_frame",
    "score_detections",
    "summary_line",
    "synthetic_frame",
    "synthetic_video",
    "truth_table",
]
