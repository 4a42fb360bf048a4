"""Progress and messages of long batch work: ``logging``, a bar, plain lines in a log file.

tqdm turns itself off when stderr is not a terminal, which is exactly where the longest
jobs run (``nohup ... 2> sweep.log``, a SLURM job's log): they would say nothing until
they end. :class:`Progress` keeps the bar for terminals and otherwise writes one line
every :data:`LOG_EVERY_S` seconds and one at the end (none for a batch done within the
first interval)::

    sweep: 290/350 runs, clogged=140, failed=0, 41.0 min elapsed, ~8 min left

Messages go through the ``clogkit`` :mod:`logging` logger (:data:`logger`): notes at
WARNING, stage timings at DEBUG (:func:`stage`). The command line sets its level with
:func:`configure_logging` (``-q``: errors only, no progress; ``-v``: timings too); a
program or notebook that leaves it alone gets progress and Python's usual handling of
log records.
"""

from __future__ import annotations

import contextlib
import logging
import sys
import time

#: Seconds between plain progress lines when stderr is not a terminal.
LOG_EVERY_S = 60.0

#: The logger of all clogkit messages (notes, timings).
logger = logging.getLogger("clogkit")

#: ``configure_logging`` verbosities and the logger level each sets.
LEVELS = {-1: logging.ERROR, 0: logging.INFO, 1: logging.DEBUG}

_now = time.monotonic  # the clock (module-level so tests can step it)


def is_terminal(stream) -> bool:
    """Whether ``stream`` is an interactive terminal (False for files, pipes, closed
    or replaced streams)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


#: Line prefixes by level (INFO and DEBUG have none).
_PREFIX = {logging.WARNING: "note: ", logging.ERROR: "error: ", logging.CRITICAL: "error: "}


class _StderrHandler(logging.Handler):
    """Writes each record as one ``clogkit: ...`` line to the *current* ``sys.stderr``
    (so a replaced stderr, as test runners and ``2> file`` give, gets it)."""

    def emit(self, record: logging.LogRecord) -> None:
        try:
            text = " ".join(record.getMessage().split())
            print(f"clogkit: {_PREFIX.get(record.levelno, '')}{text}", file=sys.stderr)
            sys.stderr.flush()
        except Exception:  # pragma: no cover - logging must never raise
            self.handleError(record)


def configure_logging(verbosity: int = 0) -> None:
    """Set what the command line shows on stderr.

    Parameters
    ----------
    verbosity : {-1, 0, 1}
        -1 (``-q``): errors only, no progress, no notes; 0: progress and notes;
        1 (``-v``): also the time each stage took.
    """
    if verbosity not in LEVELS:
        raise ValueError(f"verbosity must be -1, 0 or 1, got {verbosity!r}")
    logger.setLevel(LEVELS[verbosity])
    for handler in [h for h in logger.handlers if isinstance(h, _StderrHandler)]:
        logger.removeHandler(handler)
    logger.addHandler(_StderrHandler())
    logger.propagate = False


def quiet() -> bool:
    """True when the ``clogkit`` logger was set above INFO (``-q``): no progress."""
    return logger.level > logging.INFO


@contextlib.contextmanager
def stage(name: str):
    """Time a stage of a command; logs ``time: NAME 1.23 s`` at DEBUG (``-v``)."""
    start = time.perf_counter()
    try:
        yield
    finally:
        logger.debug("time: %s %.2f s", name, time.perf_counter() - start)


class Progress:
    """Count finished items of a batch and show it on stderr.

    Parameters
    ----------
    total : int
        Items in the whole batch (done before included).
    desc : str
        Name shown first (``"sweep"``, ``"analyze"``).
    unit : str
        Singular item name (``"run"``, ``"file"``); lines say ``{unit}s``.
    initial : int
        Items already done before this call (a resumed batch); the time left is
        estimated from the items done in this call only.
    enabled : bool
        False: show nothing (also when :func:`quiet`).
    stream : file, optional
        Default ``sys.stderr``.
    estimate : bool
        Whether lines give the time left (False where the total is only an upper bound,
        e.g. droplets of a run that may clog).
    """

    def __init__(
        self,
        total: int,
        *,
        desc: str,
        unit: str,
        initial: int = 0,
        enabled: bool = True,
        stream=None,
        estimate: bool = True,
    ):
        from tqdm import tqdm

        enabled = enabled and not quiet()
        self.estimate = estimate
        self._printed_at = None
        self.total = int(total)
        self.desc = desc
        self.unit = unit
        self.done = int(initial)
        self.initial = int(initial)
        self.postfix: dict = {}
        self._stream = sys.stderr if stream is None else stream
        self._lines = enabled and not is_terminal(self._stream)
        self._start = self._last = _now()
        self._printed = False
        self._bar = tqdm(
            total=self.total,
            initial=self.initial,
            desc=desc,
            unit=unit,
            file=self._stream,
            disable=not enabled or self._lines,
            dynamic_ncols=True,
        )

    def update(self, n: int = 1, **postfix) -> None:
        """Count ``n`` more items done; ``postfix`` (e.g. ``clogged=3``) is shown beside."""
        self.done += n
        self.postfix.update(postfix)
        self._bar.update(n)
        if postfix:
            self._bar.set_postfix(self.postfix)
        now = _now()
        # a batch shorter than one interval stays silent: its result lines say enough
        due = now - self._last >= LOG_EVERY_S
        final = self.done >= self.total and (self._printed or now - self._start >= LOG_EVERY_S)
        if self._lines and (due or final):
            self._print(now)

    def _state(self) -> tuple:
        return (self.done, tuple(self.postfix.items()))

    def _print(self, now: float) -> None:
        self._last = now
        self._printed = True
        self._printed_at = self._state()
        print(self.line(now - self._start), file=self._stream, flush=True)

    def line(self, elapsed_s: float) -> str:
        """The plain progress line after ``elapsed_s`` seconds."""
        parts = [f"{self.desc}: {self.done}/{self.total} {self.unit}s"]
        parts += [f"{key}={value}" for key, value in self.postfix.items()]
        parts.append(f"{elapsed_s / 60:.1f} min elapsed")
        this_call = self.done - self.initial
        left = self.total - self.done
        if self.estimate and left > 0 and this_call > 0:
            parts.append(f"~{elapsed_s / this_call * left / 60:.0f} min left")
        return ", ".join(parts)

    def close(self) -> None:
        """End the bar; in a log file, a last line if the state changed since the last
        one (a batch that stops short of its total, as a run that clogs)."""
        self._bar.close()
        if self._lines and self._printed and self._printed_at != self._state():
            self._print(_now())
        if logger.isEnabledFor(logging.DEBUG):
            logger.debug(
                "time: %s %d %ss in %.2f s",
                self.desc,
                self.done - self.initial,
                self.unit,
                _now() - self._start,
            )

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
