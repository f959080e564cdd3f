"""Fuzz every service and action of the stack with ``--n`` generated requests each (default 10,000).

The table of targets, their request strategies, budgets and contracts is ``contact_common.testing.fuzz.TARGETS``
(the test suite runs the same table with a few hundred requests per target). Each node is started as its own
process on an isolated ROS domain; every answer is checked (answered within budget + ``--margin``, success ⇔
SUCCESS, a failure says why, a success meets its contract), the node must stay alive, and its resident memory is
read after the first 10 % of requests and at the end.

Prints one table row per target (requests, successes, failures by code, contract/budget violations, crashes, p99
and max answer time, memory growth), the first violations, and a JSON last line.

    python bench/fuzz.py --n 10000 --only plan_object_trajectory predict_contacts
"""

from __future__ import annotations

import argparse
import faulthandler
import json
import signal
import sys
import time

from contact_common.testing import BenchSession
from contact_common.testing.fuzz import TARGETS, FuzzReport, NodeSet, run_target


def progress_bar(total: int, name: str):
    """A progress callback printing one updating line to stderr."""
    t0 = time.monotonic()

    def show(report: FuzzReport) -> None:
        k = report.requests
        if k % 25 and k != total:
            return
        width = 30
        done = int(width * k / max(total, 1))
        rate = k / max(time.monotonic() - t0, 1e-9)
        sys.stderr.write(f"\r{name:30s} [{'#' * done}{'.' * (width - done)}] {k}/{total} {rate:6.1f}/s "
                         f"violations {report.violation_count}")
        if k == total:
            sys.stderr.write("\n")
        sys.stderr.flush()

    return show


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=10_000, help="requests per target")
    parser.add_argument("--only", nargs="+", default=None, help="targets to run (default: all)",
                        choices=[t.name for t in TARGETS])
    parser.add_argument("--seed", type=int, default=0, help="hypothesis seed (the same seed, the same requests)")
    parser.add_argument("--margin", type=float, default=3.0, help="seconds allowed on top of each budget")
    args = parser.parse_args()
    faulthandler.register(signal.SIGUSR1, all_threads=True)  # kill -USR1 <pid>: where is it?

    targets = [t for t in TARGETS if args.only is None or t.name in args.only]
    rows = []
    with BenchSession("fuzz") as session:
        node = NodeSet(session.launcher, session.ros)
        for t in targets:
            proc = node(t.node)
            report = run_target(session.ros, t, n=args.n, alive=proc.alive, pid=proc.pid, margin_s=args.margin,
                                seed=args.seed, progress=progress_bar(args.n, t.name))
            rows.append((report.summary(), report.violations))
    leftovers, log_dir = session.leftovers, session.log_dir

    head = f"{'target':30s} {'requests':>8s} {'ok':>6s} {'violations':>10s} {'crashes':>7s} {'p99 s':>7s} " \
           f"{'max s':>7s} {'RSS +MiB':>8s}  failures by code"
    print(head.replace("RSS +MiB", "RSS +MiB (anon)"))
    print("-" * len(head))
    for s, _ in rows:
        codes = ", ".join(f"{k} {v}" for k, v in s["failures_by_code"].items())
        print(f"{s['target']:30s} {s['requests']:8d} {s['successes']:6d} {s['violations']:10d} {s['crashes']:7d} "
              f"{s['p99_s']:7.3f} {s['max_s']:7.3f} {s['rss_growth_mib']:8.1f}  {codes}")
    for s, found in rows:
        for v in found[:3]:
            print(f"  {s['target']}: {v[:400]}")
    if leftovers:
        print(f"processes that would not stop: {leftovers}")
    print(f"node logs in {log_dir}")
    print(json.dumps({"bench": "fuzz", "n": args.n, "seed": args.seed, "margin_s": args.margin,
                      "targets": [s for s, _ in rows]}))
    return 0 if all(s["violations"] == 0 and s["crashes"] == 0 for s, _ in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
