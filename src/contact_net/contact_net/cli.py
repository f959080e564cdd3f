"""``contact_net``: one command for the network's offline work.

Each subcommand lives in its own module and is imported only when used, so ``contact_net --help``
stays fast. A subcommand module exposes ``main(argv: list[str]) -> int``.
"""

from __future__ import annotations

import importlib
import sys

SUBCOMMANDS = {
    "generate": ("contact_net.datagen", "synthesise training examples (Ray), sharded, resumable"),
    "dataset": ("contact_net.dataset_cli", "inspect a generated set: counts, card, rendered examples"),
    "train": ("contact_net.train", "train the heatmap network from shards, resumable"),
    "render": ("contact_net.render", "render a prediction (contact heat + force arrows) to PNG"),
    "hand-cloud": ("contact_net.hand_cloud", "sample 2048 points + normals on a hand's meshes at its open pose"),
}


def usage() -> str:
    width = max(map(len, SUBCOMMANDS))
    lines = ["usage: contact_net <command> [options]", "", "commands:"]
    lines += [f"  {name:<{width}}  {help_}" for name, (_, help_) in SUBCOMMANDS.items()]
    lines += ["", "`contact_net <command> --help` for a command's options."]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if not argv or argv[0] in ("-h", "--help"):
        print(usage())
        return 0
    name, rest = argv[0], argv[1:]
    if name not in SUBCOMMANDS:
        print(f"contact_net: unknown command {name!r}\n\n{usage()}", file=sys.stderr)
        return 2
    module = importlib.import_module(SUBCOMMANDS[name][0])
    return int(module.main(rest) or 0)


if __name__ == "__main__":
    sys.exit(main())
