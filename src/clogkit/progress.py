"""Progress of long batch work: a tqdm bar in a terminal, plain lines in a log file.

tqdm turns itself off when stderr is not a terminal, which is exactly where the longest
jobs run (``nohup ... 2> sweep.log``, a SLURM job's log): they would say nothing until
they end. :class:`Progress` keeps the bar for terminals and otherwise writes one line
every :data:`LOG_EVERY_S` seconds and one at the end (none for a batch done within the
first interval)::

    sweep: 290/350 runs, clogged=140, failed=0, 41.0 min elapsed, ~8 min left
"""

from __future__ import annotations

import sys
import time

#: Seconds between plain progress lines when stderr is not a terminal.
LOG_EVERY_S = 60.0

_now = time.monotonic  # the clock (module-level so tests can step it)


def is_terminal(stream) -> bool:
    """Whether ``stream`` is an interactive terminal (False for files, pipes, closed
    or replaced streams)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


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
        False: show nothing.
    stream : file, optional
        Default ``sys.stderr``.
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
    ):
        from tqdm import tqdm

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
            self._last = now
            self._printed = True
            print(self.line(now - self._start), file=self._stream, flush=True)

    def line(self, elapsed_s: float) -> str:
        """The plain progress line after ``elapsed_s`` seconds."""
        parts = [f"{self.desc}: {self.done}/{self.total} {self.unit}s"]
        parts += [f"{key}={value}" for key, value in self.postfix.items()]
        parts.append(f"{elapsed_s / 60:.1f} min elapsed")
        this_call = self.done - self.initial
        left = self.total - self.done
        if left > 0 and this_call > 0:
            parts.append(f"~{elapsed_s / this_call * left / 60:.0f} min left")
        return ", ".join(parts)

    def close(self) -> None:
        self._bar.close()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
