"""clogkit: clogging of soft particles in quasi-2D hoppers.

Video analysis of hopper trials, rheometer fits (Hertz, Poisson, friction), a numba
bubble-model simulator of the hopper, synthetic videos for self-validation, and the
clogging statistics that compare experiments with simulations.

The package imports nothing heavy at top level; import the submodules you need, e.g.
``from clogkit.hopper import Hopper`` or ``from clogkit import tables``.
"""

from clogkit._version import __version__
from clogkit.errors import ClogkitError

__all__ = ["ClogkitError", "__version__"]
