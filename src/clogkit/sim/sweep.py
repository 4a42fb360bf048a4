"""Parameter sweeps of the hopper simulator: many runs, resumable, on Dask.

A sweep is every combination of gravity ``g`` (with ``F0`` fixed, so ``g/F0`` varies),
exit width ``w/d`` and run index. Each finished run's trial row is recorded as soon as it
completes; ``DIR/sweep.json`` holds the full parameter set. Rerunning the same sweep on
the same folder skips the runs already recorded.

Storage (the folder's layout; :func:`load_done` reads it, :func:`record_row` and
:func:`compact` write it):

* ``DIR/trials.csv``: the compacted table users read (trials contract plus ``run``,
  ``seed``; sorted by ``g_over_f0, w_over_d, run``), with its provenance sidecar. Written
  only by :func:`compact`, atomically (temporary file, then rename).
* ``DIR/trials.log.jsonl``: the append-only results log: one JSON object (a complete
  trial row) per line, appended by :func:`record_row` as each run completes. Recording a
  run is one ``write`` of one line, so it costs the same at row 100 000 as at row 10
  (``benchmarks/bench_sweep_log.py``). A line cut short by a kill is ignored (that run
  is simply run again).
* :func:`compact` folds the log into ``trials.csv`` and then deletes the log: at the end
  of every :func:`run_sweep`, when a sweep resumes on a folder with a log left over, and
  during a sweep at most every :data:`COMPACT_EVERY_S` seconds (so ``trials.csv`` is
  never more than that behind). A row found both in the table and in the log (a kill
  between the two steps of a compaction) is the same run, kept once.
* A folder written before the log existed (only ``trials.csv``) is read as it is; its
  rows are rewritten only when a compaction has new rows to add.

Guarantees:

* **Nothing lost, nothing doubled.** Each completed run is on disk (log line, flushed and
  fsynced) before the sweep moves on, and every reader (:func:`load_done`) deduplicates
  by the run key (:data:`RUN_KEY`), so a sweep killed at any moment, even by ``SIGKILL``,
  leaves only complete runs, each once. A Dask worker that dies mid-run loses nothing
  either: the scheduler runs its task again elsewhere and the client records each task's
  row once, when its future completes.
* **Seeds independent of scheduling.** A run's seed is derived from (sweep seed, g, F0,
  w/d, run index) alone (:func:`run_seed`), so 1 worker and 8 give identical rows; the
  table is kept sorted by (g, w/d, run) so the files are identical too.
* **No silent mixing.** Reusing a folder with different parameters is an error. The one
  change allowed is *more* runs per point (``--runs 100`` on a 50-run sweep): the first
  50 runs of every point are the same runs either way (a run's seed does not depend on
  the total), so the sweep is extended in place, and ``sweep.json`` records when and
  from how many runs.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
import warnings
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import pandas as pd

from clogkit import tables
from clogkit.errors import ClogkitWarning, InputError, ParameterError
from clogkit.io.atomic import (
    atomic_write_json,
    atomic_write_text,
    remove_stale_partials,
    to_jsonable,
)
from clogkit.sim.model import sim_default

TRIALS_FILE = "trials.csv"
#: The append-only results log (JSON lines) that :func:`compact` folds into TRIALS_FILE.
LOG_FILE = "trials.log.jsonl"
SPEC_FILE = "sweep.json"
ERRORS_FILE = "errors.log"
#: Longest time between compactions while a sweep runs, seconds.
COMPACT_EVERY_S = 60.0
#: Columns that identify one run of a sweep.
RUN_KEY = ("g_over_f0", "w_over_d", "run")
_DECIMALS = 10  # w/d values from START:STOP:STEP are rounded to this many decimals


def parse_widths(text: str) -> list[float]:
    """Parse ``"START:STOP:STEP"`` (inclusive of STOP) or ``"0.8,0.85,0.9"`` into w/d values.

    Examples
    --------
    >>> parse_widths("0.75:0.9:0.05")
    [0.75, 0.8, 0.85, 0.9]
    >>> parse_widths("1.75, 1.9")
    [1.75, 1.9]
    """
    text = text.strip()
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            start, stop, step = parts
            if step <= 0 or stop < start:
                raise ParameterError(f"w/d range {text!r}: need START <= STOP and STEP > 0")
            count = math.floor((stop - start) / step + 1e-9) + 1
            values = [round(start + k * step, _DECIMALS) for k in range(count)]
        else:
            values = [round(float(p), _DECIMALS) for p in text.split(",") if p.strip()]
    except ValueError:
        raise ParameterError(
            f"cannot read w/d values {text!r}: use START:STOP:STEP or a comma list"
        ) from None
    if not values or any(not v > 0 for v in values):
        raise ParameterError(f"w/d values must be positive, got {text!r}")
    if len(set(values)) != len(values):
        raise ParameterError(f"w/d values repeat in {text!r}")
    return values


def run_seed(sweep_seed: int, g: float, f0: float, w_over_d: float, run: int) -> int:
    """The seed of one run, from its identity only (not from scheduling order).

    A BLAKE2 hash of the exact float values (``float.hex``) and integers, folded to 63
    bits: stable across processes, machines and Python versions.
    """
    key = "|".join(
        [
            str(int(sweep_seed)),
            float(g).hex(),
            float(f0).hex(),
            float(w_over_d).hex(),
            str(int(run)),
        ]
    )
    digest = hashlib.blake2b(key.encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") & ((1 << 63) - 1)


@dataclass(frozen=True)
class SweepTask:
    """One run of a sweep: what a worker process receives and runs (:func:`run_one`).

    Parameters
    ----------
    g, f0 : float
        Gravity and contact stiffness of the run.
    w_over_d : float
        Exit width over the mean diameter.
    run : int
        Run index at this (g, w/d) point.
    n : int
        Droplets.
    seed : int
        The run's seed (:func:`run_seed` of the sweep seed and the run's identity).
    sim : dict
        Further :class:`clogkit.sim.model.SimParams` fields shared by every run.
    """

    g: float
    f0: float
    w_over_d: float
    run: int
    n: int
    seed: int
    sim: dict = field(default_factory=dict)

    @classmethod
    def of(cls, *, g, f0, w_over_d, run, n, seed, sim) -> SweepTask:
        """The task of run ``run`` at (g, w/d) of a sweep with seed ``seed``."""
        return cls(
            g=g,
            f0=f0,
            w_over_d=w_over_d,
            run=int(run),
            n=n,
            seed=run_seed(seed, g, f0, w_over_d, int(run)),
            sim=dict(sim),
        )

    @property
    def trial(self) -> str:
        """The trial name of the run's row: ``g0.1-w0.8-r3``."""
        return f"g{self.g:g}-w{self.w_over_d:g}-r{self.run}"

    def params(self):
        """The run's :class:`clogkit.sim.model.SimParams` (raises ParameterError for
        parameters the simulator refuses: an unstable dt, an absurd chamber, ...)."""
        from clogkit.sim.model import SimParams

        return SimParams(
            g=self.g, f0=self.f0, w_over_d=self.w_over_d, n=self.n, seed=self.seed, **self.sim
        )

    def describe(self) -> str:
        """``g=0.1 w/d=0.8 run=3 seed=...``: the run in an error line."""
        return f"g={self.g:g} w/d={self.w_over_d:g} run={self.run} seed={self.seed}"


@dataclass(frozen=True)
class SweepSpec:
    """Everything that defines a sweep (stored in ``sweep.json``).

    Parameters
    ----------
    g : sequence of float
        Gravity values; with ``f0`` they give g/F0.
    w_over_d : sequence of float
        Exit widths over the mean diameter d = 2⟨R⟩.
    runs : int
        Runs per (g, w/d) point.
    f0 : float
        Contact stiffness F0.
    n : int
        Droplets per run.
    seed : int
        Sweep seed from which every run's seed derives (:func:`run_seed`).
    sim : dict
        Further :class:`clogkit.sim.model.SimParams` fields shared by every run
        (``wall_angle_deg``, ``dt``, ``max_time``, ``wall_force``, ``stop``, ...).
    """

    g: tuple[float, ...]
    w_over_d: tuple[float, ...]
    runs: int
    f0: float = sim_default("f0")
    n: int = sim_default("n")
    seed: int = 0
    sim: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "g", tuple(float(v) for v in self.g))
        object.__setattr__(
            self, "w_over_d", tuple(round(float(v), _DECIMALS) for v in self.w_over_d)
        )
        if not self.g or any(not v > 0 for v in self.g):
            raise ParameterError(f"g values must be positive, got {list(self.g)}")
        if not self.f0 > 0:
            raise ParameterError(f"F0 must be positive, got {self.f0}")
        if self.runs < 1:
            raise ParameterError(f"runs must be >= 1, got {self.runs}")
        if self.n < 1:
            raise ParameterError(f"n must be >= 1, got {self.n}")
        if len(set(self.g)) != len(self.g):
            raise ParameterError(f"g values repeat: {list(self.g)}")

    def tasks(self) -> list[SweepTask]:
        """One :class:`SweepTask` per run.

        Run index outermost, so a sweep stopped early (or still going) already holds a
        few runs at every (g, w/d) point rather than all runs of the first points.
        """
        return [
            SweepTask.of(
                g=g, f0=self.f0, w_over_d=w, run=run, n=self.n, seed=self.seed, sim=self.sim
            )
            for run in range(self.runs)
            for g in self.g
            for w in self.w_over_d
        ]

    def to_dict(self) -> dict:
        return to_jsonable(asdict(self))

    @classmethod
    def from_dict(cls, d: dict) -> SweepSpec:
        return cls(
            g=tuple(d["g"]),
            w_over_d=tuple(d["w_over_d"]),
            runs=int(d["runs"]),
            f0=float(d["f0"]),
            n=int(d["n"]),
            seed=int(d["seed"]),
            sim=dict(d.get("sim") or {}),
        )


def run_one(task: SweepTask) -> dict:
    """Run one simulation of a sweep and return its trial row (top-level: picklable)."""
    from clogkit.sim.run import run_simulation

    result = run_simulation(task.params())
    row = dict(result.trial_row)
    row["run"] = task.run
    row["trial"] = task.trial
    return row


def _key(g_over_f0: float, w_over_d: float, run: int) -> tuple:
    return (round(float(g_over_f0), 12), round(float(w_over_d), _DECIMALS), int(run))


def _task_key(task: SweepTask) -> tuple:
    # the trial row's g_over_f0: the model parameter rho g <R>^2 / F0
    sim = task.sim
    control = sim.get("rho", 1.0) * task.g * sim.get("radius_mean", 1.0) ** 2 / task.f0
    return _key(control, task.w_over_d, task.run)


def _check_spec(out_dir: Path, spec: SweepSpec) -> dict | None:
    """The folder's ``sweep.json`` record (None for a new folder), checked against ``spec``.

    Raises :class:`ParameterError` unless the recorded sweep is the same, or the same with
    fewer runs per point (which ``spec`` then extends).
    """
    spec_path = out_dir / SPEC_FILE
    if not spec_path.exists():
        return None
    try:
        old = json.loads(spec_path.read_text())
        old_spec = SweepSpec.from_dict(old["sweep"])
    except (ValueError, KeyError, TypeError) as exc:
        raise InputError(spec_path, f"not a clogkit sweep description ({exc})") from None
    if old_spec != spec:
        mine, theirs = spec.to_dict(), old_spec.to_dict()
        differ = [k for k in mine if mine[k] != theirs.get(k)]
        if differ == ["runs"] and spec.runs > old_spec.runs:
            return old
        details = "; ".join(f"{k}: {theirs.get(k)} there, {mine[k]} now" for k in differ)
        hint = " (a sweep can gain runs per point, not lose them)" if differ == ["runs"] else ""
        raise ParameterError(
            f"{out_dir} already holds a sweep with other parameters ({details}){hint}; "
            "use a new folder (out_dir=DIR) or rerun with the same parameters"
        )
    return old


def _read_log(out_dir: Path) -> list[dict]:
    """The complete lines of the results log (a last line cut short by a kill is left
    out; any other unreadable line is an error naming the file and line)."""
    path = out_dir / LOG_FILE
    if not path.exists():
        return []
    data = path.read_bytes()
    lines = data.split(b"\n")
    # the text after the last newline is a line still being written, or cut short
    complete, tail = lines[:-1], lines[-1]
    rows = []
    for number, line in enumerate(complete, start=1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except ValueError:
            raise InputError(path, f"line {number} is not a JSON trial row") from None
        if not isinstance(row, dict):
            raise InputError(path, f"line {number} is not a JSON trial row")
        rows.append(row)
    if tail.strip():
        try:
            row = json.loads(tail)
        except ValueError:
            row = None
        if isinstance(row, dict):
            rows.append(row)
    return rows


def _dedupe_sorted(frame: pd.DataFrame) -> pd.DataFrame:
    if not len(frame):
        return frame
    keys = pd.Series(
        [_key(*k) for k in frame[list(RUN_KEY)].itertuples(index=False)], index=frame.index
    )
    frame = frame[~keys.duplicated(keep="first")]
    return frame.sort_values(list(RUN_KEY), kind="stable").reset_index(drop=True)


def load_done(out_dir: str | os.PathLike) -> pd.DataFrame:
    """Every row recorded in ``out_dir``: the compacted ``trials.csv`` and the results
    log, each run once, sorted by :data:`RUN_KEY` (an empty frame if none).

    Reads either layout: a folder with only ``trials.csv`` (written before the log
    existed) is returned as it is.
    """
    out_dir = Path(out_dir)
    path = out_dir / TRIALS_FILE
    table = tables.read_table(path, "trials") if path.exists() else pd.DataFrame()
    logged = _read_log(out_dir)
    if not logged:
        return table
    log = tables.coerce(tables.validate(pd.DataFrame(logged), "trials"), "trials")
    frames = [f for f in (table, log) if len(f)]
    missing = [c for c in RUN_KEY if c not in log.columns]
    if missing:
        raise InputError(out_dir / LOG_FILE, f"not a sweep log (no {', '.join(missing)})")
    return _dedupe_sorted(pd.concat(frames, ignore_index=True))


def record_row(out_dir: str | os.PathLike, row: dict) -> None:
    """Append one completed run's trial row to the results log, durably.

    One ``write`` of one JSON line on a file opened for appending, then ``fsync``: the
    cost does not depend on how many rows the sweep already holds.
    """
    from clogkit.io.atomic import to_jsonable

    line = json.dumps(to_jsonable(row), allow_nan=False).encode() + b"\n"
    fd = os.open(Path(out_dir) / LOG_FILE, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        os.write(fd, line)
        os.fsync(fd)
    finally:
        os.close(fd)


def compact(
    out_dir: str | os.PathLike,
    spec: SweepSpec,
    *,
    rows: pd.DataFrame | None = None,
    command: str | None = None,
) -> pd.DataFrame:
    """Fold the results log into ``trials.csv`` (atomically), then delete the log.

    Parameters
    ----------
    out_dir : path
    spec : SweepSpec
        Recorded in the table's provenance.
    rows : pandas.DataFrame, optional
        Every row of the folder, when the caller already holds them (what
        :func:`load_done` would return); read from disk otherwise.
    command : str, optional
        Command line for the provenance.

    Returns
    -------
    pandas.DataFrame
        The compacted table. Without a log there is nothing to fold: ``trials.csv`` is
        left untouched (an old folder's rows are not rewritten).
    """
    out_dir = Path(out_dir)
    log = out_dir / LOG_FILE
    if rows is None:
        rows = load_done(out_dir)
    if not log.exists():
        return rows
    if len(rows):
        ordered = _dedupe_sorted(rows)
        tables.write_table(
            ordered,
            out_dir / TRIALS_FILE,
            kind="trials",
            parameters={"sweep": spec.to_dict()},
            command=command,
        )
    else:
        ordered = rows
    log.unlink()
    return ordered


@dataclass
class SweepReport:
    """What a call of :func:`run_sweep` did."""

    total: int
    already_done: int
    completed: int
    failed: list = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def ok(self) -> bool:
        return not self.failed


def run_sweep(
    spec: SweepSpec,
    out_dir: str | os.PathLike,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    command: str | None = None,
) -> SweepReport:
    """Run (or resume) a sweep into ``out_dir``.

    Parameters
    ----------
    spec : SweepSpec
    out_dir : path
        Output folder; created if needed. Holds ``sweep.json``, ``trials.csv`` (trials
        contract plus ``run``, ``seed``; compacted when the call returns), while it runs
        the results log ``trials.log.jsonl`` (see the module docstring) and, if any run
        failed, ``errors.log``.
    workers : int, optional
        Local Dask worker processes (default: core count; 1 runs in this process).
    scheduler : str, optional
        Address of an existing Dask scheduler (then ``workers`` is ignored).
    progress : bool
        Progress on stderr as :class:`clogkit.progress.Progress` shows it (a bar in a
        terminal, plain lines in a log file); False: none.
    command : str, optional
        Command line recorded in ``sweep.json``.

    Returns
    -------
    SweepReport
    """
    from clogkit.io.atomic import provenance
    from clogkit.parallel import run_tasks
    from clogkit.progress import Progress

    out_dir = Path(out_dir)
    # Parameters the simulator refuses are refused before anything is written: one
    # run of every (g, w/d) point is checked here (the rest run with other seeds only).
    for task in spec.tasks():
        if task.run == 0:
            task.params()
    out_dir.mkdir(parents=True, exist_ok=True)
    recorded = _check_spec(out_dir, spec)
    # A sweep killed mid-write leaves its temporary file behind (never a partial table).
    remove_stale_partials(out_dir)
    done = load_done(out_dir)
    if (out_dir / LOG_FILE).exists():  # a sweep killed before it compacted
        done = compact(out_dir, spec, rows=done, command=command)
    done_keys = set()
    if len(done):
        missing = [c for c in RUN_KEY if c not in done.columns]
        if missing:
            raise InputError(out_dir / TRIALS_FILE, f"not a sweep table (no {', '.join(missing)})")
        done_keys = {_key(*k) for k in done[list(RUN_KEY)].itertuples(index=False)}
    meta = provenance({"sweep": spec.to_dict()}, command=command)
    meta["sweep"] = spec.to_dict()
    if recorded is None:
        atomic_write_json(out_dir / SPEC_FILE, meta)
    elif recorded["sweep"]["runs"] != spec.runs:
        # extended: the new command reproduces the whole table on its own (same seeds);
        # the first record's date and each extension are kept
        from_runs = int(recorded["sweep"]["runs"])
        history = list(recorded.get("extended", []))
        history.append(
            {
                "from_runs": from_runs,
                "to_runs": spec.runs,
                "command": meta["command"],
                "previous_command": recorded.get("command"),
                "clogkit_version": meta["clogkit_version"],
                "at": meta["created"],
            }
        )
        warnings.warn(
            f"{out_dir}: extending the sweep from {from_runs} to {spec.runs} "
            "runs per point (the runs already recorded are kept)",
            ClogkitWarning,
            stacklevel=2,
        )
        meta.update(created=recorded.get("created", meta["created"]), extended=history)
        atomic_write_json(out_dir / SPEC_FILE, meta)

    tasks = spec.tasks()
    todo = [t for t in tasks if _task_key(t) not in done_keys]
    report = SweepReport(total=len(tasks), already_done=len(tasks) - len(todo), completed=0)
    new_rows: list[dict] = []
    clogs = int(done["clogged"].fillna(False).astype(bool).sum()) if len(done) else 0
    start = time.monotonic()
    last_compaction = start
    errors = []

    def fold() -> None:
        nonlocal done, new_rows, last_compaction
        if new_rows:
            frames = [f for f in (done, pd.DataFrame(new_rows)) if len(f)]
            done = compact(out_dir, spec, rows=pd.concat(frames, ignore_index=True))
            new_rows = []
        last_compaction = time.monotonic()

    with Progress(
        len(tasks),
        desc="sweep",
        unit="run",
        initial=report.already_done,
        enabled=progress,
    ) as bar:
        for task, row, error in run_tasks(run_one, todo, workers=workers, scheduler=scheduler):
            if error is not None:
                errors.append(f"{task.describe()}: {type(error).__name__}: {error}")
                report.failed.append(task)
                atomic_write_text(out_dir / ERRORS_FILE, "\n".join(errors) + "\n")
            else:
                record_row(out_dir, row)
                new_rows.append(row)
                report.completed += 1
                clogs += bool(row.get("clogged"))
                if time.monotonic() - last_compaction > COMPACT_EVERY_S:
                    fold()
            bar.update(1, clogged=clogs, failed=len(report.failed))
    fold()
    report.wall_s = time.monotonic() - start
    return report


def sweep_from_options(
    *,
    g: Sequence[float],
    w_over_d: Sequence[float],
    runs: int,
    f0: float | None = None,
    n: int | None = None,
    seed: int = 0,
    **sim,
) -> SweepSpec:
    """Build a :class:`SweepSpec`, dropping options left at None (they take the defaults)."""
    counts = {k: v for k, v in {"f0": f0, "n": n}.items() if v is not None}
    return SweepSpec(
        g=tuple(g),
        w_over_d=tuple(w_over_d),
        runs=runs,
        seed=seed,
        sim={k: v for k, v in sim.items() if v is not None},
        **counts,
    )


__all__ = [
    "COMPACT_EVERY_S",
    "LOG_FILE",
    "RUN_KEY",
    "TRIALS_FILE",
    "SweepReport",
    "SweepSpec",
    "SweepTask",
    "compact",
    "load_done",
    "parse_widths",
    "record_row",
    "run_one",
    "run_seed",
    "run_sweep",
    "sweep_from_options",
]
