"""The single-scale ``ring`` look: a bright disk with a dark rim (back-lit droplets), sized
to the outer edge: the rim width, measured per video from touching neighbours
(:func:`clogkit.vision.looks.disk.contact_rim_width`), is added to the inner edge. Shares
the ``disk`` look's code (:mod:`.disk`).
"""

from __future__ import annotations

from clogkit.vision.detect import N_RAYS
from clogkit.vision.looks.disk import _detect_channel, calibrate_single_scale


def calibrate(image, *, diameter=None, polarity="auto", n_rays=N_RAYS):
    """Settings of the ``ring`` look (see :func:`clogkit.vision.detect.calibrate`)."""
    return calibrate_single_scale(
        image, diameter=diameter, polarity=polarity, look="ring", n_rays=n_rays
    )


def detect(channel, settings, frame, *, n_rays=N_RAYS, region=None):
    """Detections of one particles-bright channel (``region`` is not used)."""
    return _detect_channel(channel, settings, frame, n_rays=n_rays)
