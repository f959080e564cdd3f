"""The graph YAML as ``ros2 launch`` sees it, for a real ROS install (launch + launch_ros).

Two routes, one mapping (:func:`node_kwargs`) from a :class:`~contact_common.graph.NodeSpec`
to the keyword arguments of ``launch_ros.actions.Node``:

* :func:`generate_launch_source` writes a standalone Python launch file
  (``contact_launch GRAPH.yaml --generate-launch OUT.launch.py``);
* :func:`launch_nodes` builds the ``Node`` actions at launch time; ``config/graphs/graph.launch.py``
  uses it with ``graph:=path.yaml``, so the YAML stays the single description of a graph.

The mapping matches what ``contact_launch`` runs: ``name`` and ``namespace`` become
``-r __node:=`` / ``-r __ns:=``; ``parameters`` lists the params file first and the inline
values (overrides included) second, so the inline values win as they do on
``contact_launch``'s command lines; a required node gets ``on_exit=Shutdown()`` unless it respawns
(``respawn=True, respawn_delay=respawn_delay_s``: ros2 launch restarts it at that fixed delay,
with neither contact_launch's growing back-off nor its ``max_respawns`` limit); an executable
given as a ``.py`` file runs with the launching Python (``executable=sys.executable``, the
script first in ``arguments``), other files by path, package executables by package.

launch and launch_ros are imported only by :func:`launch_nodes`; the rest of this module
runs without ROS.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from contact_common.graph import GraphSpec, NodeSpec


@dataclass(frozen=True)
class _Expr:
    """A value the generated file computes, written there as this Python expression."""

    source: str

    def __repr__(self) -> str:
        return self.source


def shutdown_reason(spec: NodeSpec) -> str:
    return f"required node '{spec.name}' exited"


def node_kwargs(
    spec: NodeSpec,
    *,
    path: Callable[[Path], Any] = str,
    python: Any = sys.executable,
) -> dict[str, Any]:
    """Keyword arguments of ``launch_ros.actions.Node`` for ``spec`` (without ``on_exit``).

    ``path`` turns a resolved file path into the value to pass and ``python`` is the
    interpreter of ``.py`` executables; the generator passes expressions for both.
    """
    kwargs: dict[str, Any] = {}
    arguments: list[Any] = list(spec.args)
    if spec.is_file:
        assert spec.path is not None  # load_graph resolves every file executable
        if spec.path.suffix == ".py":
            kwargs["executable"] = python
            arguments.insert(0, path(spec.path))
        else:
            kwargs["executable"] = path(spec.path)
    else:
        kwargs["package"] = spec.package
        kwargs["executable"] = spec.executable
    kwargs["name"] = spec.name
    if spec.namespace:
        kwargs["namespace"] = spec.namespace
    if arguments:
        kwargs["arguments"] = arguments
    parameters: list[Any] = []
    if spec.params_file is not None:
        parameters.append(path(spec.params_file))
    if spec.parameters:
        parameters.append(dict(spec.parameters))
    if parameters:
        kwargs["parameters"] = parameters
    if spec.remappings:
        kwargs["remappings"] = list(spec.remappings.items())
    if spec.env:
        kwargs["additional_env"] = dict(spec.env)
    kwargs["output"] = "screen"
    if spec.respawn:  # ros2 launch restarts it after a fixed delay, with no limit (no back-off there)
        kwargs["respawn"] = True
        kwargs["respawn_delay"] = spec.respawn_delay_s
    return kwargs


def launch_nodes(graph: GraphSpec) -> list[Any]:
    """The graph's ``launch_ros.actions.Node`` actions (needs launch and launch_ros)."""
    from launch.actions import Shutdown
    from launch_ros.actions import Node

    nodes = []
    for spec in graph.nodes:
        kwargs = node_kwargs(spec)
        if spec.required and not spec.respawn:
            kwargs["on_exit"] = Shutdown(reason=shutdown_reason(spec))
        nodes.append(Node(**kwargs))
    return nodes


def _render(value: Any, indent: str) -> str:
    """``repr`` of a value, one item per line where the one-line form is long."""
    inline = repr(value)
    if len(inline) + len(indent) <= 100 or not isinstance(value, list | dict) or not value:
        return inline
    inner = indent + "    "
    if isinstance(value, dict):
        items = [f"{inner}{key!r}: {_render(item, inner)}," for key, item in value.items()]
        return "{\n" + "\n".join(items) + f"\n{indent}}}"
    items = [f"{inner}{_render(item, inner)}," for item in value]
    return "[\n" + "\n".join(items) + f"\n{indent}]"


def generate_launch_source(graph: GraphSpec, *, relative_to: Path | None = None) -> str:
    """A standalone ``ros2 launch`` file (Python) that starts ``graph``'s nodes.

    With ``relative_to`` (the folder the file will be written to), paths that share more
    than ``/`` with it are written relative to the launch file's own location, so a
    generated file inside the repository keeps working where the repository is moved;
    other paths are absolute.
    """
    relative_paths = []

    def path(p: Path) -> Any:
        if relative_to is None or os.path.commonpath([p, relative_to]) == os.path.sep:
            return str(p)
        relative_paths.append(p)
        return _Expr(f"os.path.normpath(os.path.join(HERE, {os.path.relpath(p, relative_to)!r}))")

    nodes = []
    for spec in graph.nodes:
        kwargs = node_kwargs(spec, path=path, python=_Expr("sys.executable"))
        if spec.required and not spec.respawn:
            kwargs["on_exit"] = _Expr(f"Shutdown(reason={shutdown_reason(spec)!r})")
        nodes.append("        Node(")
        nodes += [f"            {key}={_render(value, '            ')}," for key, value in kwargs.items()]
        nodes.append("        ),")
    source = "\n".join(nodes)

    lines = [
        f'"""ros2 launch file for the graph {graph.name!r}, generated by contact_launch.',
        "",
        f"Source: {graph.path}. Do not edit: change the YAML and regenerate with",
        f"    contact_launch {graph.path} --generate-launch <this file>",
        "or start the YAML itself with config/graphs/graph.launch.py graph:=<graph file>.",
        '"""',
        "",
    ]
    stdlib = [name for name, used in (("os", relative_paths), ("sys", "sys.executable" in source)) if used]
    if stdlib:
        lines += [f"import {name}" for name in stdlib] + [""]
    lines.append("from launch import LaunchDescription")
    if any(spec.required and not spec.respawn for spec in graph.nodes):
        lines.append("from launch.actions import Shutdown")
    lines += ["from launch_ros.actions import Node", ""]
    if relative_paths:
        lines += ["HERE = os.path.dirname(os.path.abspath(__file__))", ""]
    lines += ["", "def generate_launch_description():", "    return LaunchDescription([", source, "    ])"]
    return "\n".join(lines) + "\n"
