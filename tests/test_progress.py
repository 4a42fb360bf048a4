"""Progress: a bar for terminals, plain lines for log files."""

import io

import clogkit.progress as progress_module
from clogkit.progress import Progress, is_terminal


class FakeTerminal(io.StringIO):
    def isatty(self):
        return True


def test_log_file_gets_lines_with_counts_and_time_left(monkeypatch):
    monkeypatch.setattr(progress_module, "LOG_EVERY_S", 0.0)
    log = io.StringIO()
    with Progress(10, desc="sweep", unit="run", initial=6, stream=log) as bar:
        bar.update(1, clogged=2)
        bar.update(3, clogged=4)
    lines = log.getvalue().splitlines()
    assert lines[0].startswith("sweep: 7/10 runs, clogged=2, ") and "min left" in lines[0]
    assert lines[1].startswith("sweep: 10/10 runs, clogged=4, ") and "left" not in lines[1]


def test_time_left_comes_from_this_calls_items_only():
    bar = Progress(100, desc="sweep", unit="run", initial=90, stream=io.StringIO())
    bar.update(2)
    # 2 items in 120 s: 8 left take 8 minutes, whatever the 90 done before took
    assert bar.line(120.0) == "sweep: 92/100 runs, 2.0 min elapsed, ~8 min left"
    bar.close()


def test_lines_are_rate_limited_and_a_short_batch_is_silent(monkeypatch):
    log = io.StringIO()
    with Progress(50, desc="analyze", unit="file", stream=log) as bar:
        for _ in range(50):
            bar.update(1)
    # LOG_EVERY_S = 60 s: a batch done within a minute prints nothing (its own result
    # lines say enough: one bad file still gives exactly one error line)
    assert log.getvalue() == ""
    # one due line during a long batch, then the final one
    clock = iter([0.0, 61.0, 70.0])
    monkeypatch.setattr(progress_module, "_now", lambda: next(clock))
    log = io.StringIO()
    with Progress(2, desc="analyze", unit="file", stream=log) as bar:
        bar.update(1)
        bar.update(1)
    assert log.getvalue().splitlines() == [
        "analyze: 1/2 files, 1.0 min elapsed, ~1 min left",
        "analyze: 2/2 files, 1.2 min elapsed",
    ]


def test_terminal_gets_the_bar_not_lines(monkeypatch):
    monkeypatch.setattr(progress_module, "LOG_EVERY_S", 0.0)
    tty = FakeTerminal()
    with Progress(3, desc="sweep", unit="run", stream=tty) as bar:
        bar.update(3)
    assert "3/3" in tty.getvalue() and "min elapsed" not in tty.getvalue()


def test_disabled_shows_nothing_and_odd_streams_are_not_terminals():
    log = io.StringIO()
    with Progress(3, desc="sweep", unit="run", enabled=False, stream=log) as bar:
        bar.update(3)
    assert log.getvalue() == ""
    closed = io.StringIO()
    closed.close()
    assert not is_terminal(closed) and not is_terminal(object())


def test_a_batch_stopping_short_of_its_total_gets_a_last_line(monkeypatch):
    # a run that clogs never reaches its total of droplets: the end state is still logged
    clock = iter([0.0, 61.0, 62.0, 130.0])
    monkeypatch.setattr(progress_module, "_now", lambda: next(clock))
    log = io.StringIO()
    with Progress(100, desc="simulate", unit="droplet", stream=log, estimate=False) as bar:
        bar.update(40, left=60)
        bar.update(10, left=50)  # within the minute: no line yet
    assert log.getvalue().splitlines() == [
        "simulate: 40/100 droplets, left=60, 1.0 min elapsed",
        "simulate: 50/100 droplets, left=50, 2.2 min elapsed",
    ]


def test_quiet_logger_turns_progress_off(monkeypatch):
    import logging

    monkeypatch.setattr(progress_module, "LOG_EVERY_S", 0.0)
    logger = progress_module.logger
    monkeypatch.setattr(logger, "level", logging.ERROR)
    assert progress_module.quiet()
    log = io.StringIO()
    with Progress(2, desc="sweep", unit="run", stream=log) as bar:
        bar.update(2)
    assert log.getvalue() == ""
    monkeypatch.setattr(logger, "level", logging.NOTSET)  # a program that never set it
    assert not progress_module.quiet()
