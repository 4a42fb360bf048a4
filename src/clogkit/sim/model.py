"""Parameters of a bubble-model hopper run, and the hopper they imply.

The model (Durian 1995, in the variant of Tewari et al. 1999, as the paper uses it) is
strictly 2D and overdamped; its equations, sign conventions and the run protocol are in
``docs/simulator.md`` and :mod:`clogkit.sim.kernels`. Lengths are in units of the mean
radius ``R`` (``radius_mean = 1``), so the mean diameter is ``d = 2``.

Examples
--------
>>> p = SimParams(g=0.1, w_over_d=0.87)
>>> p.time_step, p.exit_width
(0.1, 1.74)
>>> SimParams(g=1e-4, w_over_d=3.0).time_step
1.0
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass, fields

from clogkit.errors import ParameterError
from clogkit.hopper import Hopper

#: Readings of the paper's wall force direction (see docs/simulator.md).
WALL_FORCES = ("corner", "normal")
#: Stop rules: the paper's exact criterion, and the cheaper arch-based early stop.
STOP_RULES = ("exact", "arch")

#: Area fraction assumed for the settled pile when sizing the funnel.
PILE_PACKING = 0.85
#: Area fraction of the random start in the box above the funnel.
PLACEMENT_PACKING = 0.30


def _finite_positive(name: str, value, *, allow_zero: bool = False) -> None:
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool) and math.isfinite(value)
    if not ok or value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ParameterError(f"{name} must be a finite number {bound}, got {value!r}")


@dataclass(frozen=True)
class SimParams:
    """Parameters of one bubble-model hopper run.

    Parameters
    ----------
    g : float
        Gravity (force per R**2 and per rho); the control parameter is ``g / f0``.
    w_over_d : float
        Exit width over the nominal mean diameter ``d = 2 radius_mean``.
    f0 : float
        Contact stiffness F0 (default 1).
    n : int
        Number of droplets (default 800).
    wall_angle_deg : float
        Angle of both walls to the HORIZONTAL, degrees, in (0, 90) (default 34).
    seed : int
        Seed of the radii and the random start.
    dt : float, optional
        RK4 time step. Default: ``0.1 c / f0``, or ``1.0 c / f0`` when
        ``g / f0 <= 1e-4`` (the paper's 0.1, and 1.0 at g = 1e-4, for F0 = c = 1).
    max_time : float, optional
        Cap on the simulated time after gravity is switched toward the exit; a run
        stopped by it is ``unfinished``.
    rho, b, c : float
        2D density, pair viscosity and plate drag (all 1 in the paper). ``b = 0`` turns
        the pair viscosity off.
    radius_mean, radius_sd : float
        Gaussian radius distribution (draws <= 0 are redrawn).
    wall_force : {"corner", "normal"}
        Direction of the wall force: away from the closest point of the wall segment
        (``"corner"``: the paper's r_wall at the closest point; at the exit corners it
        points away from the corner) or along the wall's own inward normal everywhere
        (``"normal"``).
    stop : {"exact", "arch"}
        ``"exact"``: clogged when the max speed of the droplets left is below
        ``clog_speed * rho g / c`` (the paper's criterion). ``"arch"``: also stop as
        clogged as soon as an arch spans the exit and its droplets all move slower than
        ``arch_speed * rho g / c`` (cheaper at low g; see docs/simulator.md for the test
        that it gives the same outcomes).
    trajectory_every : int, optional
        Record the trajectory every this many steps (None: no trajectory).
    clog_speed : float
        Threshold of the exact clog criterion, in units of ``rho g / c`` (1e-10).
    arch_speed : float
        Threshold of the ``"arch"`` early stop, in units of ``rho g / c`` (1e-6).
    relax_speed : float
        The reversed-gravity relaxation ends when the max speed is below
        ``relax_speed * rho g / c`` (1e-2).
    relax_max_time : float, optional
        Cap on the relaxation time (default: 20 times the time to rise through the
        chamber at the terminal velocity ``rho g / c``).
    speed_every : int, optional
        Steps between rows of the speed time series (default: the steps to fall
        ``0.1 radius_mean`` at the terminal velocity, at least 1).
    """

    g: float
    w_over_d: float
    f0: float = 1.0
    n: int = 800
    wall_angle_deg: float = 34.0
    seed: int = 0
    dt: float | None = None
    max_time: float | None = None
    rho: float = 1.0
    b: float = 1.0
    c: float = 1.0
    radius_mean: float = 1.0
    radius_sd: float = 0.1
    wall_force: str = "corner"
    stop: str = "exact"
    trajectory_every: int | None = None
    clog_speed: float = 1e-10
    arch_speed: float = 1e-6
    relax_speed: float = 1e-2
    relax_max_time: float | None = None
    speed_every: int | None = None

    def __post_init__(self):
        _finite_positive("g", self.g)
        _finite_positive("w_over_d (exit width over diameter)", self.w_over_d)
        _finite_positive("f0", self.f0)
        if isinstance(self.n, bool) or not isinstance(self.n, numbers.Integral) or self.n < 1:
            raise ParameterError(f"n (number of droplets) must be an integer >= 1, got {self.n!r}")
        angle = self.wall_angle_deg
        if not (isinstance(angle, numbers.Real) and math.isfinite(angle) and 0.0 < angle < 90.0):
            raise ParameterError(
                f"wall_angle_deg must be in (0, 90) degrees (to the horizontal), got {angle!r}"
            )
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
            raise ParameterError(f"seed must be an integer >= 0, got {self.seed!r}")
        if self.dt is not None:
            _finite_positive("dt", self.dt)
        if self.max_time is not None:
            _finite_positive("max_time", self.max_time)
        _finite_positive("rho", self.rho)
        _finite_positive("b", self.b, allow_zero=True)
        _finite_positive("c", self.c)
        _finite_positive("radius_mean", self.radius_mean)
        _finite_positive("radius_sd", self.radius_sd, allow_zero=True)
        if self.wall_force not in WALL_FORCES:
            raise ParameterError(
                f"wall_force must be one of {', '.join(WALL_FORCES)}, got {self.wall_force!r}"
            )
        if self.stop not in STOP_RULES:
            raise ParameterError(f"stop must be one of {', '.join(STOP_RULES)}, got {self.stop!r}")
        for name in ("trajectory_every", "speed_every"):
            value = getattr(self, name)
            if value is not None and (
                isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 1
            ):
                raise ParameterError(f"{name} must be an integer >= 1, got {value!r}")
        for name in ("clog_speed", "arch_speed", "relax_speed"):
            _finite_positive(name, getattr(self, name))
        if self.relax_max_time is not None:
            _finite_positive("relax_max_time", self.relax_max_time)

    # -- derived quantities ---------------------------------------------------------------
    @property
    def g_over_f0(self) -> float:
        """The control parameter g / F0."""
        return self.g / self.f0

    @property
    def time_step(self) -> float:
        """The RK4 time step used (``dt``, or the paper's default)."""
        if self.dt is not None:
            return float(self.dt)
        base = 1.0 if self.g_over_f0 <= 1e-4 else 0.1
        return base * self.c / self.f0

    @property
    def terminal_speed(self) -> float:
        """Free-fall speed rho g / c of an isolated droplet."""
        return self.rho * self.g / self.c

    @property
    def exit_width(self) -> float:
        """Exit width w = w_over_d * 2 radius_mean (length units R)."""
        return self.w_over_d * 2.0 * self.radius_mean

    @property
    def speed_interval(self) -> int:
        """Steps between rows of the speed time series."""
        if self.speed_every is not None:
            return self.speed_every
        return max(1, round(0.1 * self.radius_mean / (self.terminal_speed * self.time_step)))

    def hopper(self) -> Hopper:
        """The chamber of this run: funnel, vertical box above it and a lid.

        The funnel is sized to hold the settled pile (``n`` droplets at area fraction
        :data:`PILE_PACKING`); the box above it holds the random start at area fraction
        :data:`PLACEMENT_PACKING`, plus a margin of two radii. The lid closes the box so
        the droplets can pack against it while gravity is reversed.
        """
        mean_r2 = self.radius_mean**2 + self.radius_sd**2
        droplet_area = self.n * math.pi * mean_r2
        cot = 2.0 / math.tan(math.radians(self.wall_angle_deg))
        w = self.exit_width
        # Funnel area  H w + H^2 cot / 2  equal to the settled pile's area.
        pile = droplet_area / PILE_PACKING
        funnel = (-w + math.sqrt(w * w + 2.0 * cot * pile)) / cot
        funnel = max(funnel, 4.0 * self.radius_mean)
        top_width = w + funnel * cot
        box = droplet_area / (PLACEMENT_PACKING * top_width) + 2.0 * (
            self.radius_mean + 4.0 * self.radius_sd
        )
        box = max(box, 4.0 * (self.radius_mean + 4.0 * self.radius_sd))
        return Hopper(
            exit_width=w,
            wall_angle_deg=float(self.wall_angle_deg),
            funnel_height=funnel,
            box_height=box,
            lid=True,
        )

    def to_dict(self) -> dict:
        """Plain-dict form (every field, as given; ``dt`` None means the default)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> SimParams:
        """Inverse of :meth:`to_dict` (unknown keys are an error)."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - names)
        if unknown:
            raise ParameterError(f"unknown simulation parameter(s): {', '.join(unknown)}")
        return cls(**d)
