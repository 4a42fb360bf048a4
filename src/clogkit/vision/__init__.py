"""Video analysis: detection, hopper geometry, tracking, trial outcome, batch pipeline.

Modules: :mod:`~clogkit.vision.detect` (particles), :mod:`~clogkit.vision.hopper_fit`
(walls, exit, flow), :mod:`~clogkit.vision.track` (linking, velocities, outflow),
:mod:`~clogkit.vision.trial` (splitting, drained/clogged, arch),
:mod:`~clogkit.vision.analyze` (per-file pipeline and batch), :mod:`~clogkit.vision.overlay`
(drawing), :mod:`~clogkit.vision.kernels` (numba).
"""
