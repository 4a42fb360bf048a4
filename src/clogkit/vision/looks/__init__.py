"""The table of particle looks: each look is one module with ``calibrate`` and ``detect``.

``calibrate(image, *, diameter, polarity, n_rays) -> DetectorSettings`` decides the look's
settings on one frame; ``detect(channel, settings, frame, *, n_rays) -> DataFrame`` finds
the particles of a frame already turned into the settings' particles-bright channel
(:func:`clogkit.vision.detect.to_channel`). A new look is one new module here plus one
line in :data:`LOOKS`. Channel preparation (:mod:`clogkit.vision.detect`) and the ray-edge
refinement (:mod:`clogkit.vision.kernels`, :mod:`clogkit.vision.evidence`) are shared.

``auto`` (:mod:`.auto`) is the general look: sizes from a scale space, per-particle
evidence. ``disk``, ``ring``, ``core`` and ``bead`` are the single-scale looks tuned to
clogkit's synthetic hopper videos (their code is still in :mod:`clogkit.vision.detect`).
"""

from __future__ import annotations

from types import SimpleNamespace


def _legacy(name):
    from clogkit.vision import detect as d

    def calibrate(image, *, diameter=None, polarity="auto", n_rays=d.N_RAYS):
        if name == "core":
            return d.calibrate_core(image, diameter=diameter, polarity=polarity, n_rays=n_rays)
        if name == "bead":
            return d.calibrate_bead(image, diameter=diameter, polarity=polarity, n_rays=n_rays)
        return d.calibrate_single_scale(
            image, diameter=diameter, polarity=polarity, look=name, n_rays=n_rays
        )

    def detect(channel, settings, frame, *, n_rays=d.N_RAYS):
        fn = {"core": d._detect_core, "bead": d._detect_bead}.get(name, d._detect_channel)
        return fn(channel, settings, frame, n_rays=n_rays)

    return SimpleNamespace(calibrate=calibrate, detect=detect)


def get_look(name: str):
    """The look module (an object with ``calibrate`` and ``detect``) named ``name``."""
    from clogkit.errors import ParameterError

    if name not in LOOKS:
        raise ParameterError(f"look must be one of {', '.join(LOOKS)}, got {name!r}")
    if name == "auto":
        from clogkit.vision.looks import auto

        return auto
    return _legacy(name)


#: The looks, by name.
LOOKS = ("auto", "disk", "ring", "core", "bead")
