"""``contact_launch``: the command line that starts a graph of node processes described in one YAML file.

The wheel-based environment has no ``ros2 launch``, so starting the stack is our own code,
in three parts this command line puts together: the graph model (file format, validation,
node command lines) is :mod:`contact_common.graph`, the process supervisor is
:mod:`contact_common.supervisor`, and :mod:`contact_common.launch_file` turns the same graph
into a ``ros2 launch`` file for a real ROS install, so the YAML stays the one description.

Command line
------------
::

    contact_launch GRAPH.yaml [-p NODE.PARAM:=VALUE ...] [--dry-run] [--log-dir DIR]
                   [--shutdown-timeout S] [--start-grace S] [--generate-launch OUT.launch.py]

Respawn
-------
A node with ``respawn: true`` in the graph file (optional ``respawn_delay_s``, default 1 s, and
``max_respawns``, default 5) is started again whenever it exits while the graph runs, after a
back-off that doubles with each restart (``respawn_delay_s * 2**k``, at most 60 s).  Once its
``max_respawns`` restarts are used up, its next exit counts as that of any other node: a
required one stops the graph with exit 1.  The keys are validated strictly
(:mod:`contact_common.graph`); the restarts are the supervisor's (:mod:`contact_common.supervisor`).

Exit codes (details in :data:`~contact_common.graph.EXIT_CODES_HELP`, which ``contact_launch --help``
prints): 0 the graph ended cleanly, 1 a required node failed or a node did not stop cleanly,
2 cannot start (bad command line or graph file, a node that could not be spawned).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from contact_common.graph import EXIT_CANNOT_START, EXIT_CODES_HELP, EXIT_OK, GraphError, dry_run_lines, load_graph
from contact_common.launch_file import generate_launch_source
from contact_common.supervisor import Supervisor


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="contact_launch",
        description="Start the nodes of a graph YAML file, each in its own process group, with prefixed output. "
        "Ctrl-C (SIGINT) or SIGTERM stops them all: SIGINT, then SIGTERM, then SIGKILL of the group.",
        epilog=EXIT_CODES_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("graph", type=Path, help="graph file (format: config/graphs/README.md)")
    parser.add_argument(
        "-p",
        "--param",
        dest="overrides",
        action="append",
        default=[],
        metavar="NODE.PARAM:=VALUE",
        help="override a node's parameter (wins over parameters and params_file); repeatable",
    )
    parser.add_argument("--dry-run", action="store_true", help="print the command lines and exit")
    parser.add_argument("--log-dir", type=Path, metavar="DIR", help="also write NODE.log and NODE.pid here")
    parser.add_argument(
        "--shutdown-timeout",
        type=float,
        default=5.0,
        metavar="S",
        help="seconds to wait after SIGINT, and again after SIGTERM, before escalating (default 5)",
    )
    parser.add_argument(
        "--start-grace",
        type=float,
        default=10.0,
        metavar="S",
        help="when stopping, wait at most this long for nodes still starting (a node has started once it "
        "reported so, printed a line or ran this long) before sending SIGINT (default 10)",
    )
    parser.add_argument(
        "--generate-launch",
        type=Path,
        metavar="OUT.launch.py",
        help="write a ros2 launch file for this graph and exit (paths in the same tree are relative to it)",
    )
    return parser


def _error(message: str) -> int:
    print(f"contact_launch: error: {message}", file=sys.stderr)
    return EXIT_CANNOT_START


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    opts = parser.parse_args(argv)
    if not opts.shutdown_timeout > 0:
        return _error(f"--shutdown-timeout must be positive, got {opts.shutdown_timeout}")
    if not opts.start_grace >= 0:
        return _error(f"--start-grace must not be negative, got {opts.start_grace}")
    generating = opts.generate_launch is not None
    try:
        graph = load_graph(opts.graph, opts.overrides, resolve_executables=not generating)
    except GraphError as exc:
        return _error(str(exc))

    if generating:
        out = opts.generate_launch
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(generate_launch_source(graph, relative_to=out.resolve().parent))
        except OSError as exc:
            return _error(f"{out}: cannot write: {exc.strerror}")
        print(f"contact_launch: wrote {out} ({len(graph.nodes)} node(s)); run it with: ros2 launch {out}")
        return EXIT_OK
    if opts.dry_run:
        print("\n".join(dry_run_lines(graph)))
        return EXIT_OK

    return Supervisor(graph, log_dir=opts.log_dir, shutdown_timeout_s=opts.shutdown_timeout,
                      start_grace_s=opts.start_grace).run()


if __name__ == "__main__":
    sys.exit(main())
