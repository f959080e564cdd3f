"""The graph model of ``contact_launch``: the graph YAML file, its strict validation, node command lines.

A graph file describes the node processes of one bring-up.  This module reads and validates
it into a :class:`GraphSpec` and builds each node's command line; it runs nothing.  The
process supervisor is :mod:`contact_common.supervisor`, :mod:`contact_common.launch_file`
turns the same graph into a ``ros2 launch`` file for a real ROS install, and the command line
``contact_launch`` (:mod:`contact_common.bringup`) puts the three together, so the YAML stays
the one description.

Graph file
----------
::

    graph: demo                        # name, for messages (default: the file's stem)
    env: {SOME_VAR: value}             # optional extra environment for every node
    nodes:                             # started in this order
      - name: talker                   # node name (-r __node:=NAME) and log prefix; unique
        package: contact_common        # ROS package (ros2 run / launch_ros lookup)
        executable: some_exe           # as in `ros2 run PKG EXE`; or a path (see below)
        args: [--flag, value]          # optional, before --ros-args; ${VAR} / ${VAR:-default} expanded
        namespace: /robot              # optional (-r __ns:=NS), absolute
        parameters: {rate_hz: 10.0}    # optional inline parameters (-p NAME:=VALUE);
                                       #   nested mappings become dotted names
        params_file: ../params/t.yaml  # optional (--params-file), relative to the graph file
        remappings: {chatter: /other}  # optional (-r FROM:=TO)
        required: true                 # default true: when it exits the whole graph stops
        respawn: false                 # default false: true restarts the node when it exits (below)
        respawn_delay_s: 1.0           # only with respawn: wait before the first restart [s] (default 1)
        max_respawns: 5                # only with respawn: restarts allowed (default 5; 0 = none)
        env: {OTHER: value}            # optional, per node (wins over the graph's env)

* ``executable`` without a ``/`` is looked up like ``ros2 run``: ``<prefix>/lib/<package>/<exe>``
  for each prefix of ``AMENT_PREFIX_PATH``, then ``PATH``; ``package`` is required then.
  An ``executable`` with a ``/`` is a file, relative to the graph file's folder; a ``.py``
  file runs with the Python interpreter running ``contact_launch``, anything else must be
  executable.  ``package`` is optional (informational) for such files.
* ``args`` may name environment variables of the ``contact_launch`` process: ``${NAME}`` (an
  error when unset) or ``${NAME:-default}`` (the default when unset or empty), e.g. the bag a
  player replays (``config/graphs/replay.yaml``).  A generated launch file holds the values
  of the generation.
* Parameter precedence, lowest first: ``params_file``, ``parameters``, ``-p`` on the
  ``contact_launch`` command line (the node's command line puts them in that order, and in
  ROS the later one wins).
* ``respawn: true``: when the node exits (for any reason) while the graph runs, it is started
  again with the same command line after ``respawn_delay_s``, doubling the delay after each
  restart (``respawn_delay_s * 2**k`` before restart ``k + 1``, at most
  :data:`MAX_RESPAWN_DELAY_S`); the count is kept over the graph's life.  Once
  ``max_respawns`` restarts are used up, its next exit is treated as a node without
  ``respawn`` (a required node stops the graph with exit 1).  ``respawn_delay_s`` and
  ``max_respawns`` without ``respawn: true`` are errors.
* Unknown keys, duplicate keys or node names, wrong types, a missing executable or params
  file are errors that name the file and the entry.

A node's command line (:func:`node_command`)::

    EXE [ARGS...] --ros-args -r __node:=NAME [-r __ns:=NS] [--params-file FILE]
                  [-p NAME:=VALUE ...] [-r FROM:=TO ...]

The exit codes of a bring-up (:data:`EXIT_CODES_HELP`) are defined here too, since both the
supervisor and the command line return them.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import yaml

from contact_common.node import ros_arguments
from contact_geometry.config import check_keys, load_yaml

# Exit codes of contact_launch (the supervisor's and the command line's).
EXIT_OK = 0
EXIT_NODE_FAILED = 1
EXIT_CANNOT_START = 2

EXIT_CODES_HELP = """\
exit codes:
  0  the graph ended cleanly: stopped by SIGINT/SIGTERM (or a required node exited with 0)
     and every node still running then stopped on SIGINT within the timeout (exit 0,
     or death by that SIGINT)
  1  a required node exited with a non-zero code or was killed by a signal, or a node
     needed SIGTERM/SIGKILL, exited non-zero or left processes behind while the graph
     was stopping
  2  cannot start: bad command line, invalid graph file, a node that could not be spawned
Exits of nodes with `required: false` are reported and never change the exit code by
themselves; when every node has exited and none was required, the code is 0.
A node with `respawn: true` is started again when it exits (a doubling back-off, at most
max_respawns times); only its exit after the last restart counts as above.
No node is signalled while it is still starting: stopping waits (at most --start-grace)
until each has reported its start (every node run by contact_common's node runner does),
printed a line, or run that long."""

GRAPH_KEYS = ("graph", "env", "nodes")
NODE_KEYS = (
    "name",
    "package",
    "executable",
    "args",
    "namespace",
    "parameters",
    "params_file",
    "remappings",
    "required",
    "respawn",
    "respawn_delay_s",
    "max_respawns",
    "env",
)
DEFAULT_RESPAWN_DELAY_S = 1.0
DEFAULT_MAX_RESPAWNS = 5
MAX_RESPAWN_DELAY_S = 60.0  # the back-off's cap [s]

_NODE_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_NAMESPACE = re.compile(r"^(/|(/[A-Za-z_][A-Za-z0-9_]*)+)$")
_SCALARS = (bool, int, float, str)


class GraphError(ValueError):
    """An invalid graph file or override; the message names the file and the entry."""


@dataclass(frozen=True)
class NodeSpec:
    """One node of a graph, validated, with paths resolved."""

    name: str
    executable: str  # as written in the graph file
    path: Path | None = None  # the file that runs: a graph-relative path, or the lookup's result
    package: str | None = None
    args: tuple[str, ...] = ()
    namespace: str | None = None
    parameters: Mapping[str, Any] = field(default_factory=dict)  # dotted names
    params_file: Path | None = None
    remappings: Mapping[str, str] = field(default_factory=dict)
    required: bool = True
    env: Mapping[str, str] = field(default_factory=dict)  # the graph's env, then the node's
    respawn: bool = False
    respawn_delay_s: float = DEFAULT_RESPAWN_DELAY_S  # before the first restart [s]; doubles after each
    max_respawns: int = DEFAULT_MAX_RESPAWNS

    def respawn_delay(self, restarts_done: int) -> float:
        """Seconds to wait before restart ``restarts_done + 1``: the delay doubling, capped."""
        return min(self.respawn_delay_s * 2.0**restarts_done, max(MAX_RESPAWN_DELAY_S, self.respawn_delay_s))

    @property
    def is_file(self) -> bool:
        """True when ``executable`` names a file next to the graph rather than a package's executable."""
        return "/" in self.executable


@dataclass(frozen=True)
class GraphSpec:
    """A validated graph file."""

    name: str
    path: Path
    nodes: tuple[NodeSpec, ...]
    env: Mapping[str, str] = field(default_factory=dict)

    def node(self, name: str) -> NodeSpec:
        for spec in self.nodes:
            if spec.name == name:
                return spec
        raise KeyError(name)


# --------------------------------------------------------------------------- loading


def _string_map(value: Any, where: str, key: str) -> dict[str, str]:
    if not isinstance(value, Mapping):
        raise GraphError(f"{where}: {key!r} must be a mapping, got {type(value).__name__}")
    out = {}
    for k, v in value.items():
        if not isinstance(k, str) or not k:
            raise GraphError(f"{where}: {key!r} has a key {k!r} that is not a non-empty string")
        if isinstance(v, bool):
            v = "true" if v else "false"
        if not isinstance(v, _SCALARS):
            raise GraphError(f"{where}: {key}.{k} must be a string or number, got {type(v).__name__}")
        out[k] = str(v)
    return out


def _check_parameter_value(name: str, value: Any, where: str) -> Any:
    """Values a ROS parameter can hold: a scalar or a list of scalars of one type."""
    if value is None:
        raise GraphError(f"{where}: parameter {name!r} has no value")
    if isinstance(value, _SCALARS):
        return value
    if isinstance(value, list):
        kinds = {type(v) for v in value}
        if not kinds <= set(_SCALARS) or len(kinds) > 1:
            raise GraphError(
                f"{where}: parameter {name!r} must be a list of values of one type (bool, int, float or "
                f"string), got {value!r}"
            )
        return list(value)
    raise GraphError(f"{where}: parameter {name!r} has an unsupported value {value!r}")


def _flatten_parameters(value: Any, where: str, prefix: str = "") -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise GraphError(f"{where}: 'parameters' must be a mapping, got {type(value).__name__}")
    out: dict[str, Any] = {}
    for key, item in value.items():
        if not isinstance(key, str) or not key:
            raise GraphError(f"{where}: parameter name {key!r} is not a non-empty string")
        name = f"{prefix}{key}"
        if isinstance(item, Mapping):
            out.update(_flatten_parameters(item, where, f"{name}."))
        else:
            out[name] = _check_parameter_value(name, item, where)
    return out


def find_executable(package: str, executable: str, environ: Mapping[str, str]) -> Path | None:
    """Where ``ros2 run PACKAGE EXECUTABLE`` would find it, else on ``PATH``; None if nowhere."""
    for prefix in environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if prefix:
            candidate = Path(prefix) / "lib" / package / executable
            if candidate.is_file() and os.access(candidate, os.X_OK):
                return candidate
    found = shutil.which(executable, path=environ.get("PATH", os.defpath))
    return Path(found) if found else None


def _node_where(entry: Any, index: int, where_file: str) -> str:
    """``FILE: nodes[I] ('NAME')`` for messages about one entry."""
    where = f"{where_file}: nodes[{index}]"
    if not isinstance(entry, Mapping):
        raise GraphError(f"{where}: must be a mapping with at least 'name' and 'executable'")
    name = entry.get("name")
    return f"{where} ({name!r})" if isinstance(name, str) else where


def _node_name(entry: Mapping, where: str) -> str:
    name = entry.get("name")
    if not isinstance(name, str) or not _NODE_NAME.match(name):
        raise GraphError(
            f"{where}: 'name' must be a ROS node name (letters, digits, underscores; not starting with a "
            f"digit), got {name!r}"
        )
    return name


def _node_program(entry: Mapping, where: str) -> tuple[str, str | None]:
    """The entry's ``executable`` and ``package``, type-checked."""
    executable = entry.get("executable")
    if not isinstance(executable, str) or not executable.strip():
        raise GraphError(f"{where}: 'executable' is required and must be a string")
    package = entry.get("package")
    if package is not None and (not isinstance(package, str) or not package):
        raise GraphError(f"{where}: 'package' must be a non-empty string")
    return executable, package


def _resolve_executable(
    executable: str,
    package: str | None,
    graph_dir: Path,
    resolve_executables: bool,
    node_environ: Mapping[str, str],
    where: str,
) -> Path | None:
    """The file that runs: a graph-relative path (always checked), or the package lookup's result."""
    if "/" in executable:
        path = (graph_dir / executable).resolve()
        if not path.is_file():
            raise GraphError(f"{where}: executable {executable!r} not found (looked for {path})")
        if path.suffix != ".py" and not os.access(path, os.X_OK):
            raise GraphError(
                f"{where}: executable {executable!r} ({path}) is not executable; chmod +x it, or name a .py script"
            )
        return path
    if package is None:
        raise GraphError(f"{where}: 'package' is required for executable {executable!r} (as in ros2 run PKG EXE)")
    if not resolve_executables:
        return None
    path = find_executable(package, executable, node_environ)
    if path is None:
        raise GraphError(
            f"{where}: executable {executable!r} not found in lib/{package} of AMENT_PREFIX_PATH or on PATH "
            f"(is the package installed and env.sh sourced?)"
        )
    return path


_ENV_REFERENCE = re.compile(r"\$\{([A-Za-z_][A-Za-z0-9_]*)(?::-([^}]*))?\}")


def _expand(text: str, environ: Mapping[str, str], where: str) -> str:
    """``${NAME}`` -> the variable from ``environ`` (an error when it is unset); ``${NAME:-default}`` -> the
    variable, or ``default`` when it is unset or empty (as a POSIX shell does)."""

    def value(match: re.Match) -> str:
        name, default = match.group(1), match.group(2)
        found = environ.get(name)
        if default is not None:
            return found or default
        if found is None:
            raise GraphError(f"{where}: 'args' names ${{{name}}}, but {name} is not set in the environment "
                             f"(set it, or write ${{{name}:-default}})")
        return found

    return _ENV_REFERENCE.sub(value, text)


def _node_args(entry: Mapping, where: str, environ: Mapping[str, str]) -> tuple[str, ...]:
    args = entry.get("args", [])
    plain = isinstance(args, list) and all(isinstance(a, str | int | float) and not isinstance(a, bool) for a in args)
    if not plain:
        raise GraphError(f"{where}: 'args' must be a list of strings, got {args!r}")
    return tuple(_expand(str(a), environ, where) for a in args)


def _node_namespace(entry: Mapping, where: str) -> str | None:
    namespace = entry.get("namespace")
    if namespace is not None and (not isinstance(namespace, str) or not _NAMESPACE.match(namespace)):
        raise GraphError(f"{where}: 'namespace' must be an absolute ROS namespace such as /robot, got {namespace!r}")
    return namespace


def _node_params_file(entry: Mapping, graph_dir: Path, where: str) -> Path | None:
    """The resolved ``params_file``, checked to exist and to hold a mapping."""
    if "params_file" not in entry:
        return None
    raw = entry["params_file"]
    if not isinstance(raw, str) or not raw:
        raise GraphError(f"{where}: 'params_file' must be a path string, got {raw!r}")
    params_file = (graph_dir / raw).resolve()
    if not params_file.is_file():
        raise GraphError(f"{where}: params_file {raw!r} not found (looked for {params_file})")
    content = load_yaml(params_file, "params file", error=GraphError)
    if not isinstance(content, Mapping):
        raise GraphError(
            f"{where}: params_file {raw!r} must hold a mapping of node names to "
            f"{{ros__parameters: ...}}, got {type(content).__name__}"
        )
    return params_file


def _node_required(entry: Mapping, where: str) -> bool:
    required = entry.get("required", True)
    if not isinstance(required, bool):
        raise GraphError(f"{where}: 'required' must be true or false, got {required!r}")
    return required


def _node_respawn(entry: Mapping, where: str) -> tuple[bool, float, int]:
    """``respawn``, ``respawn_delay_s``, ``max_respawns``, type- and range-checked."""
    respawn = entry.get("respawn", False)
    if not isinstance(respawn, bool):
        raise GraphError(f"{where}: 'respawn' must be true or false, got {respawn!r}")
    for key in ("respawn_delay_s", "max_respawns"):
        if key in entry and not respawn:
            raise GraphError(f"{where}: {key!r} is given but 'respawn' is not true")
    delay = entry.get("respawn_delay_s", DEFAULT_RESPAWN_DELAY_S)
    if isinstance(delay, bool) or not isinstance(delay, int | float) or not 0.0 <= delay <= MAX_RESPAWN_DELAY_S:
        raise GraphError(f"{where}: 'respawn_delay_s' must be a number of seconds in [0, {MAX_RESPAWN_DELAY_S:g}], "
                         f"got {delay!r}")
    limit = entry.get("max_respawns", DEFAULT_MAX_RESPAWNS)
    if isinstance(limit, bool) or not isinstance(limit, int) or limit < 0:
        raise GraphError(f"{where}: 'max_respawns' must be a whole number >= 0, got {limit!r}")
    return respawn, float(delay), limit


def _load_node(
    entry: Any,
    index: int,
    graph_dir: Path,
    graph_env: Mapping[str, str],
    where_file: str,
    resolve_executables: bool,
    environ: Mapping[str, str],
) -> NodeSpec:
    """One validated ``nodes[index]`` entry; the checks run in the order of the graph file's keys."""
    where = _node_where(entry, index, where_file)
    check_keys(entry, NODE_KEYS, where, error=GraphError)
    name = _node_name(entry, where)
    executable, package = _node_program(entry, where)
    env = dict(graph_env)
    if "env" in entry:
        env.update(_string_map(entry["env"], where, "env"))
    path = _resolve_executable(executable, package, graph_dir, resolve_executables, {**environ, **env}, where)
    respawn, respawn_delay_s, max_respawns = _node_respawn(entry, where)
    return NodeSpec(
        name=name,
        executable=executable,
        path=path,
        package=package,
        args=_node_args(entry, where, environ),
        namespace=_node_namespace(entry, where),
        parameters=_flatten_parameters(entry.get("parameters", {}), where),
        params_file=_node_params_file(entry, graph_dir, where),
        remappings=_string_map(entry.get("remappings", {}), where, "remappings"),
        required=_node_required(entry, where),
        env=env,
        respawn=respawn,
        respawn_delay_s=respawn_delay_s,
        max_respawns=max_respawns,
    )


def parse_override(text: str) -> tuple[str, str, Any]:
    """``"talker.rate_hz:=5.0"`` -> ``("talker", "rate_hz", 5.0)``; the value is read as YAML, like ROS does."""
    target, sep, raw = text.partition(":=")
    node, dot, param = target.partition(".")
    if not sep or not dot or not node or not param:
        raise GraphError(f"-p {text!r}: expected NODE.PARAM:=VALUE")
    try:
        value = yaml.safe_load(raw) if raw.strip() else raw
    except yaml.YAMLError:
        value = raw
    return node, param, value


def load_graph(
    path: str | os.PathLike,
    overrides: Sequence[str] = (),
    *,
    resolve_executables: bool = True,
    environ: Mapping[str, str] | None = None,
) -> GraphSpec:
    """Read and validate a graph file; apply ``-p NODE.PARAM:=VALUE`` overrides.

    ``resolve_executables=False`` skips the lookup of package executables (for a launch file
    that ``ros2 launch`` resolves on another machine); files named by path are always checked.
    Raises :class:`GraphError`.
    """
    path = Path(path)
    environ = os.environ if environ is None else environ
    where = str(path)
    data = load_yaml(path, "graph file", error=GraphError)
    if not isinstance(data, Mapping):
        raise GraphError(f"{where}: a graph file is a mapping with a 'nodes' list, got {type(data).__name__}")
    check_keys(data, GRAPH_KEYS, where, error=GraphError)
    name = data.get("graph", path.name.removesuffix(".yaml").removesuffix(".yml"))
    if not isinstance(name, str) or not name:
        raise GraphError(f"{where}: 'graph' must be a non-empty string")
    graph_env = _string_map(data.get("env", {}), where, "env")
    entries = data.get("nodes")
    if not isinstance(entries, list) or not entries:
        raise GraphError(f"{where}: 'nodes' must be a non-empty list")

    graph_dir = path.resolve().parent
    nodes: list[NodeSpec] = []
    first_index: dict[str, int] = {}
    for index, entry in enumerate(entries):
        spec = _load_node(entry, index, graph_dir, graph_env, where, resolve_executables, environ)
        if spec.name in first_index:
            raise GraphError(
                f"{where}: nodes[{index}]: duplicate node name {spec.name!r} (also nodes[{first_index[spec.name]}])"
            )
        first_index[spec.name] = index
        nodes.append(spec)

    by_name = {spec.name: spec for spec in nodes}
    for text in overrides:
        node, param, value = parse_override(text)
        if node not in by_name:
            raise GraphError(f"-p {text!r}: graph {name!r} has no node {node!r}; nodes: {', '.join(by_name)}")
        value = _check_parameter_value(param, value, f"-p {text!r}")
        spec = by_name[node]
        by_name[node] = replace(spec, parameters={**spec.parameters, param: value})
    return GraphSpec(name=name, path=path, nodes=tuple(by_name[s.name] for s in nodes), env=graph_env)


# --------------------------------------------------------------------------- command lines


def program(spec: NodeSpec) -> list[str]:
    """The argv prefix that runs the node's executable (a ``.py`` file runs with this Python)."""
    if spec.path is None:
        return [spec.executable]
    if spec.path.suffix == ".py":
        return [sys.executable, str(spec.path)]
    return [str(spec.path)]


def node_command(spec: NodeSpec) -> list[str]:
    """The node's full command line (see the module docstring for the order)."""
    ros = ros_arguments(
        node_name=spec.name,
        namespace=spec.namespace,
        params_file=spec.params_file,
        parameters=spec.parameters,
        remappings=spec.remappings,
    )
    return [*program(spec), *spec.args, *ros]


def dry_run_lines(graph: GraphSpec) -> list[str]:
    """What ``--dry-run`` prints: a comment per node and its shell-ready command line."""
    lines = [f"# graph {graph.name!r} ({graph.path}): {len(graph.nodes)} node(s), started in this order"]
    for spec in graph.nodes:
        respawn = f" (respawn: {spec.max_respawns} times, from {spec.respawn_delay_s:g} s)" if spec.respawn else ""
        lines.append(f"# {spec.name}{'' if spec.required else ' (not required)'}{respawn}")
        env = [f"{k}={v}" for k, v in spec.env.items()]
        lines.append(shlex.join(["env", *env, *node_command(spec)] if env else node_command(spec)))
    return lines
