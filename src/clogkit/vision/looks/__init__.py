"""The table of particle looks: each look is one module with ``calibrate`` and ``detect``.

``calibrate(image, *, diameter, polarity, n_rays) -> DetectorSettings`` decides the look's
settings on one frame; ``detect(channel, settings, frame, *, n_rays, region) -> DataFrame``
finds the particles of a frame already turned into the settings' particles-bright channel
(:func:`clogkit.vision.detect.to_channel`); ``region`` (bool, or None) is where particles
can be (the hopper chamber), for a look that uses it. A look may also offer
``calibrate_detect(image, *, diameter, polarity, frame) -> (settings, detections)`` when
calibrating finds the particles anyway. A new look is one new module here plus one line in
:data:`LOOKS`. Channel preparation and the candidate filters (:mod:`clogkit.vision.detect`)
and the ray-edge refinement (:mod:`clogkit.vision.kernels`, :mod:`clogkit.vision.evidence`)
are shared.

- ``auto`` (:mod:`.auto`): any round particle, each sized at its own scale, kept on its
  own evidence (the default);
- ``disk`` (:mod:`.disk`), ``ring`` (:mod:`.ring`), ``core`` (:mod:`.core`), ``bead``
  (:mod:`.bead`): single-scale looks of clogkit's hopper videos, calibrated once per video.
"""

from __future__ import annotations

import importlib

#: The looks, by name: the module that implements each.
LOOKS = {
    "auto": "clogkit.vision.looks.auto",
    "disk": "clogkit.vision.looks.disk",
    "ring": "clogkit.vision.looks.ring",
    "core": "clogkit.vision.looks.core",
    "bead": "clogkit.vision.looks.bead",
}


def get_look(name: str):
    """The module of the look ``name`` (it has ``calibrate`` and ``detect``)."""
    from clogkit.errors import ParameterError

    if name not in LOOKS:
        raise ParameterError(f"look must be one of {', '.join(LOOKS)}, got {name!r}")
    return importlib.import_module(LOOKS[name])
