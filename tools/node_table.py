"""The README's node/topic/service table, generated from what the nodes declare.

Every node module declares ``INTERFACE`` (or ``INTERFACES``, several nodes of one
executable) as a ``contact_common.node.NodeInterface``.  This script renders them as the
markdown table between the ``<!-- nodes:begin -->`` / ``<!-- nodes:end -->`` markers of
README.md; ``--write`` updates README.md, ``--check`` exits 1 when it is out of date (the
test suite runs the check).
"""

from __future__ import annotations

import argparse
import importlib
import importlib.metadata as md
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
BEGIN, END = "<!-- nodes:begin -->", "<!-- nodes:end -->"
PACKAGES = ("contact_common", "contact_perception", "contact_planner", "contact_net", "hand_controller", "sim_bridge",
            "contact_description", "contact_geometry")


def interfaces():
    seen = {}
    for ep in md.entry_points(group="console_scripts"):
        if ep.value.split(".")[0] not in PACKAGES:
            continue
        module = importlib.import_module(ep.module)
        declared = getattr(module, "INTERFACES", None) or (
            (module.INTERFACE,) if hasattr(module, "INTERFACE") else ()
        )
        for iface in declared:
            seen[(iface.package, iface.executable, iface.node_name)] = iface
    return [seen[k] for k in sorted(seen)]


def esc(text: str) -> str:
    return text.replace("|", "\\|")


def cell(endpoints) -> str:
    def one(e) -> str:
        kind = e.type.split("/")[-1]
        qos = f", {e.qos}" if e.qos not in ("-", "reliable", e.type) else ""
        return f"`{esc(e.name)}` ({esc(kind)}{qos})"

    return "<br>".join(one(e) for e in endpoints) or "–"


def table() -> str:
    rows = [
        "| package | executable | node | subscribes | publishes | services / actions | parameters |",
        "|---|---|---|---|---|---|---|",
    ]
    for i in interfaces():
        served = list(i.services) + list(i.actions)
        params = ", ".join(f"`{p.name}`" for p in i.parameters) or "–"
        rows.append(
            f"| {i.package} | `{esc(i.executable)}` | `{i.node_name}` | {cell(i.subscriptions)} | "
            f"{cell(i.publications)} | {cell(served)} | {params} |"
        )
    return "\n".join(rows)


def render(text: str) -> str:
    if BEGIN not in text or END not in text:
        raise SystemExit(f"{README} lacks the {BEGIN} / {END} markers")
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    return f"{head}{BEGIN}\n{table()}\n{END}{tail}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    group = parser.add_mutually_exclusive_group()
    group.add_argument("--write", action="store_true", help="update README.md")
    group.add_argument("--check", action="store_true", help="exit 1 when README.md is out of date")
    args = parser.parse_args()
    current = README.read_text()
    wanted = render(current)
    if args.write:
        README.write_text(wanted)
    elif args.check:
        if wanted != current:
            print("README.md node table is out of date: run `python tools/node_table.py --write`", file=sys.stderr)
            return 1
    else:
        print(table())
    return 0


if __name__ == "__main__":
    sys.exit(main())
