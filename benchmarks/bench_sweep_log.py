"""Benchmark: the cost of recording one more run in a sweep of 10, 10 000 and 100 000 rows.

Run: ``python benchmarks/bench_sweep_log.py [--quick]``

For each size a sweep folder is filled with that many synthetic trial rows (copies of one
real row of the committed g/F0 = 0.1 sweep with distinct run indices: the cost of
recording depends on the table's size, not on its values), compacted into
``trials.csv``. Then, in this process:

* **log** (what :func:`clogkit.sim.sweep.run_sweep` does per completed run): one
  :func:`clogkit.sim.sweep.record_row` call, the append of one JSON line (fsynced);
* **rewrite** (the former storage, the baseline): the whole table rewritten atomically
  with the new row, as ``trials.csv`` was after every run;
* **compact**: one :func:`clogkit.sim.sweep.compact` of the table and its log, which a
  running sweep does at most once a minute (``COMPACT_EVERY_S``) and once at the end.

It prints the median seconds of each over a few repetitions, and the ratio of the
100 000-row cost to the 10-row cost: flat (about 1) for the log, growing with the rows for
the rewrite.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import pandas as pd

REPO = Path(__file__).resolve().parents[1]
SOURCE = REPO / "results" / "paper_fig3c" / "g0.1" / "trials.csv"


def synthetic_rows(n: int) -> pd.DataFrame:
    """``n`` trial rows: one real row of the committed sweep, with runs 0 .. n-1."""
    from clogkit import tables

    row = tables.read_table(SOURCE, "trials").iloc[:1]
    rows = pd.concat([row] * n, ignore_index=True)
    rows["run"] = range(n)
    rows["trial"] = [f"g0.1-w0.75-r{k}" for k in range(n)]
    return rows


def _median_seconds(func, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        func()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def measure(n: int, repeats: int) -> dict:
    from clogkit import tables
    from clogkit.sim.sweep import LOG_FILE, SweepSpec, compact, record_row

    spec = SweepSpec(g=(0.1,), w_over_d=(0.75,), runs=n + repeats + 1, n=800)
    rows = synthetic_rows(n)
    extra = rows.iloc[-1].to_dict()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        tables.write_table(rows, folder / "trials.csv", kind="trials")
        counter = iter(range(n, n + 10 * repeats))

        def log_one():
            record_row(folder, {**extra, "run": next(counter)})

        log_s = _median_seconds(log_one, repeats)
        (folder / LOG_FILE).unlink()

        def rewrite_one():
            new = pd.concat([rows, pd.DataFrame([{**extra, "run": n}])], ignore_index=True)
            new = new.sort_values(["g_over_f0", "w_over_d", "run"], kind="stable")
            tables.write_table(new, folder / "trials.csv", kind="trials")

        rewrite_s = _median_seconds(rewrite_one, repeats)

        def compact_once():
            record_row(folder, {**extra, "run": next(counter)})
            compact(folder, spec)

        compact_s = _median_seconds(compact_once, max(1, repeats // 2))
    return {"rows": n, "log_s": log_s, "rewrite_s": rewrite_s, "compact_s": compact_s}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = parser.parse_args()
    repeats = 3 if args.quick else 9
    results = [measure(n, repeats) for n in (10, 10_000, 100_000)]
    print(f"{'rows':>8} {'log append (s)':>15} {'rewrite (s)':>12} {'compact (s)':>12}")
    for r in results:
        print(
            f"{r['rows']:>8} {r['log_s']:>15.2e} {r['rewrite_s']:>12.2e} {r['compact_s']:>12.2e}"
        )
    first, last = results[0], results[-1]
    print(
        f"100 000 rows vs 10 rows: log append x{last['log_s'] / first['log_s']:.2f}, "
        f"whole-table rewrite x{last['rewrite_s'] / first['rewrite_s']:.0f}"
    )


if __name__ == "__main__":
    main()
