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
>>> SimParams(g=1e-4, w_over_d=3.0, radius_sd=0.0).time_step
1.0
>>> round(SimParams(g=1e-4, w_over_d=3.0).time_step, 3)  # the paper's 1.0, capped
0.386
"""

from __future__ import annotations

import math
import numbers
import os
from dataclasses import asdict, dataclass, fields

import numpy as np

from clogkit.errors import ParameterError
from clogkit.hopper import Hopper

#: Readings of the paper's wall force direction (see docs/simulator.md).
WALL_FORCES = ("corner", "normal")
#: Stop rules: the paper's exact criterion, and the cheaper arch-based early stop.
STOP_RULES = ("exact", "arch")

#: The paper's clog criterion: a run has clogged when the largest droplet speed is below
#: this times the terminal speed rho g / c.
CLOG_SPEED = 1e-10
#: Largest ``g_over_f0`` (exclusive) a run accepts. The paper's model assumes the fall
#: time 1/g far longer than the contact time 1/F0 (its "(1/g) >> (1/F0) = 1") and reads
#: softness in the small-deformation limit δ/d = 2 g/F0; at g/F0 = 1 the two times are
#: equal, that δ/d is 2, and a droplet resting on a wall under its own weight alone is
#: pressed half its radius into it (it rests at h = R / (1 + g/F0) from it, R = <R>).
#: Above it the numbers would be of a model outside its own assumptions (and its stable
#: time step shrinks as 1/g: a run at g/F0 = 1e9 never finishes).
MAX_G_OVER_F0 = 1.0
#: Area fraction assumed for the settled pile when sizing the funnel.
PILE_PACKING = 0.85
#: Area fraction of the random start in the box above the funnel.
PLACEMENT_PACKING = 0.30

#: Real-axis stability limit of the classical RK4 scheme: ``y' = -lam y`` is integrated
#: stably while ``lam dt < 2.7853`` (the real root of ``|1 + z + z^2/2 + z^3/6 + z^4/24|
#: = 1``).
RK4_STABILITY = 2.785293563405282
#: Most contacts of one droplet counted in the stability bound (hexagonal coordination).
MAX_CONTACTS = 6
#: Most cells of a neighbour grid over the chamber, beyond ``GRID_CELLS_PER_DROPLET`` per
#: droplet, that a run may need (a chamber far larger than its pile is refused).
GRID_CELLS_BASE = 1_000_000
GRID_CELLS_PER_DROPLET = 1000
#: Upper estimate of the memory one droplet costs a run, bytes: the placement candidates
#: (up to 200 per droplet, x and y), the kernel's ~25 work arrays, the pair lists and the
#: output tables.
BYTES_PER_DROPLET = 4096


def draw_radii(n: int, mean: float, sd: float, rng: np.random.Generator) -> np.ndarray:
    """``n`` Gaussian radii (mean, sd), every draw <= 0 redrawn."""
    r = rng.normal(mean, sd, size=n)
    bad = r <= 0
    while bad.any():
        r[bad] = rng.normal(mean, sd, size=int(bad.sum()))
        bad = r <= 0
    return r


def stability_bound(radii, *, f0: float, b: float, c: float, weight: float) -> float:
    """Largest stable RK4 time step of the model for droplets of these radii.

    The model is overdamped, ``v_i = F_i / (c R_i^2 + b n_i)``, so a small displacement
    relaxes at the rate of the linearised force over the mobility. A pair contact
    (``F0 (1 - d/s)``, ``s = R_i + R_j >= R_i + R_min``) has normal stiffness ``F0 / s``;
    a wall (``F0 (1/h - 1/R)``) has ``F0 / h^2``, taken at the height ``h = 1 / (1/R +
    weight R^2 / F0)`` at which the droplet's own weight holds it on the wall (small
    droplets are stiffest at low gravity, large ones at high gravity). For a droplet of
    radius R with ``n`` pair contacts and one wall, Gershgorin's theorem bounds the
    largest relaxation rate by::

        lam(R, n) = (2 n F0 / (R + R_min) + F0 / h(R)^2) / (c R^2 + b n)

    (the pair viscosity ``b`` only adds damping: its lagged part contracts by
    ``b n / (c R^2 + b n) < 1``). The bound is :data:`RK4_STABILITY` over the largest
    ``lam`` over the radii and ``n = 0 .. MAX_CONTACTS``. It is the bound of one droplet
    on a wall under its own weight; a pile pressing droplets deeper into a wall is
    stiffer still, which the run's invariant check catches (a droplet through a wall).

    Parameters
    ----------
    radii : array_like
        Radii of the run (length units R).
    f0, b, c : float
        Contact stiffness, pair viscosity and plate drag.
    weight : float
        Gravity per R**2, ``rho g``.

    Returns
    -------
    float
        The time-step bound (model time units).

    Examples
    --------
    >>> round(stability_bound([1.0], f0=1.0, b=1.0, c=1.0, weight=0.0), 4)  # lam = 1
    2.7853
    """
    r = np.unique(np.asarray(radii, dtype=float))[:, None]
    r_min = float(r.min())
    h = 1.0 / (1.0 / r + weight * r**2 / f0)
    n = np.arange(MAX_CONTACTS + 1)[None, :]
    lam = (2.0 * n * f0 / (r + r_min) + f0 / h**2) / (c * r**2 + b * n)
    return float(RK4_STABILITY / lam.max())


def _physical_memory() -> int | None:
    try:
        return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return None


def _gib(n_bytes: float) -> str:
    return f"{n_bytes / 2**30:.3g} GiB"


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
        Gravity (force per R**2 and per rho); the control parameter is
        ``rho g <R>^2 / F0`` (:attr:`g_over_f0`).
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
        RK4 time step. Default: ``0.1 c <R>^3 / F0``, or ``1.0 c <R>^3 / F0`` when
        :attr:`g_over_f0` ``<= 1e-4`` (the paper's 0.1, and 1.0 at g = 1e-4, for
        F0 = c = <R> = 1), capped at the stability bound :attr:`dt_bound`. A ``dt`` above
        that bound is refused.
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
    clog_speed: float = CLOG_SPEED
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
        if not self.g_over_f0 < MAX_G_OVER_F0:
            raise ParameterError(
                f"g/F0 = rho g <R>^2 / F0 = {self.g_over_f0:g} is outside the bubble model: "
                f"it needs g/F0 << 1 (the fall time 1/g much longer than the contact time "
                f"1/F0; the paper runs 1e-4 to 0.1), refused from {MAX_G_OVER_F0:g} on"
            )
        self._check_size()
        bound = self.dt_bound
        if self.dt is not None and self.dt > bound:
            raise ParameterError(
                f"dt = {self.dt:g} is above the stability bound {bound:.3g} of this run: RK4 "
                f"needs dt * lam < {RK4_STABILITY:.4g}, and its stiffest contact (a droplet "
                f"on a wall under its weight) relaxes at lam = {RK4_STABILITY / bound:.3g} "
                f"(F0 = {self.f0:g}, c = {self.c:g}, b = {self.b:g}, rho g = "
                f"{self.rho * self.g:g}); use dt <= {bound:.3g} or leave dt at its default"
            )

    def _check_size(self) -> None:
        """Refuse a run whose memory or neighbour grid would be unreasonable."""
        n_bytes = BYTES_PER_DROPLET * self.n
        memory = _physical_memory()
        if memory is not None and n_bytes > memory // 2:
            raise ParameterError(
                f"n = {self.n} droplets would need about {_gib(n_bytes)} of memory, more "
                f"than half of this machine's {_gib(memory)}; use fewer droplets"
            )
        hopper = self.hopper()
        width = hopper.width_at(hopper.funnel_height)
        height = hopper.funnel_height + hopper.box_height
        cell = 2.0 * (self.radius_mean + 4.0 * self.radius_sd)
        cells = (width / cell + 1.0) * (height / cell + 1.0)
        limit = GRID_CELLS_BASE + GRID_CELLS_PER_DROPLET * self.n
        if cells > limit:
            raise ParameterError(
                f"w_over_d = {self.w_over_d:g} with n = {self.n} makes a chamber of "
                f"{width:.3g} x {height:.3g} R for the pile: its neighbour grid would have "
                f"{cells:.3g} cells ({_gib(8.0 * cells)}), more than the {limit:.3g} allowed "
                f"for {self.n} droplets; use a smaller w_over_d or more droplets"
            )

    # -- derived quantities ---------------------------------------------------------------
    @property
    def g_over_f0(self) -> float:
        """The model's control parameter ``rho g <R>^2 / F0`` (weight of a mean droplet
        over the contact stiffness); ``g / F0`` at the paper's rho = <R> = 1."""
        return self.rho * self.g * self.radius_mean**2 / self.f0

    def radii(self) -> np.ndarray:
        """The radii of this run: the first draws of the run's random stream (seed)."""
        rng = np.random.default_rng(self.seed)
        return draw_radii(self.n, self.radius_mean, self.radius_sd, rng)

    @property
    def dt_bound(self) -> float:
        """The RK4 stability bound of this run's time step (:func:`stability_bound` of its
        radii)."""
        cached = self.__dict__.get("_dt_bound")
        if cached is None:
            cached = stability_bound(
                self.radii(),
                f0=self.f0,
                b=self.b,
                c=self.c,
                weight=self.rho * self.g,
            )
            object.__setattr__(self, "_dt_bound", cached)
        return cached

    @property
    def time_step(self) -> float:
        """The RK4 time step used: ``dt``, or the paper's default capped at
        :attr:`dt_bound`."""
        if self.dt is not None:
            return float(self.dt)
        base = 1.0 if self.g_over_f0 <= 1e-4 else 0.1
        return min(base * self.c * self.radius_mean**3 / self.f0, self.dt_bound)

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


def sim_default(name: str):
    """The default of the :class:`SimParams` field ``name``: what a sweep spec or a
    command takes for a parameter left out (the model's defaults are written only here)."""
    for f in fields(SimParams):
        if f.name == name:
            return f.default
    raise KeyError(f"SimParams has no field {name!r}")
