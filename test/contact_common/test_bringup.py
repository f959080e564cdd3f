"""contact_launch: graph files, node command lines, the supervisor and the ros2 launch routes."""

import ast
import io
import runpy
import shlex
import signal
import stat
import subprocess
import sys
import types
from pathlib import Path

import pytest
import yaml

from contact_common.bringup import main
from contact_common.graph import GraphError, load_graph, node_command
from contact_common.launch_file import generate_launch_source, node_kwargs
from contact_common.node import parameter_text
from contact_common.supervisor import Supervisor
from contact_common.testing import repo_root, wait_until

ROOT = repo_root()
EXAMPLE = ROOT / "test" / "contact_common" / "fixtures" / "example_talker.yaml"
GENERIC_LAUNCH = ROOT / "config" / "graphs" / "graph.launch.py"
TALKER = ROOT / "test" / "contact_common" / "fixtures" / "talker_node.py"
TALKER_PARAMS = ROOT / "test" / "contact_common" / "fixtures" / "talker.params.yaml"

# Plain processes (no ROS) for the supervisor's life-cycle tests; they ignore --ros-args.
ECHO = """
import sys
print("out line", flush=True)
print("err line", file=sys.stderr, flush=True)
"""
SLEEPER = """
import time
try:  # the line counts as started: a SIGINT may follow at once, so it is printed inside the handler's reach
    print("ready", flush=True)
    while True:
        time.sleep(1)
except KeyboardInterrupt:
    pass
"""
STUBBORN = """
import signal, subprocess, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
signal.signal(signal.SIGTERM, signal.SIG_IGN)
helper = subprocess.Popen(["sleep", "300"])  # inherits the ignored signals
print(f"ready {helper.pid}", flush=True)
while True:
    time.sleep(1)
"""
SLOW_STARTER = """
import time
time.sleep(3)  # stands for a slow start-up (site's .pth hooks, heavy imports): no handler, no output yet
try:
    print("ready", flush=True)
    while True:
        time.sleep(1)
except KeyboardInterrupt:
    pass
"""
MUTE = """
import time
try:
    while True:
        time.sleep(1)
except KeyboardInterrupt:
    pass
"""
LEAVER = """
import subprocess, time
helper = subprocess.Popen(["sleep", "300"])
try:
    print(f"ready {helper.pid}", flush=True)
    while True:
        time.sleep(1)
except KeyboardInterrupt:
    pass  # exits 0, leaving the helper in its process group
"""


def write_graph(folder: Path, nodes: list, name: str = "graph.yaml", **top) -> Path:
    path = folder / name
    path.write_text(yaml.safe_dump({**top, "nodes": nodes}, sort_keys=False))
    return path


def script(folder: Path, name: str, source: str) -> str:
    path = folder / f"{name}.py"
    path.write_text(source)
    return str(path)


def gone(pid: int) -> bool:
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except FileNotFoundError:
        return True
    return text[text.rfind(")") + 2] in "ZX"


def wait_for_output(proc, text: str, timeout: float = 15.0) -> None:
    try:
        wait_until(lambda: text in proc.output(), timeout, f"{text!r} in the output")
    except TimeoutError as exc:
        raise AssertionError(f"{exc}; output so far:\n{proc.output()}") from None


# --------------------------------------------------------------------------- loading


def test_example_graph_loads():
    graph = load_graph(EXAMPLE)
    assert graph.name == "example_talker"
    assert [n.name for n in graph.nodes] == ["talker", "talker_b"]
    talker, talker_b = graph.nodes
    assert talker.path == TALKER and talker.is_file
    assert talker.namespace == "/demo"
    assert talker.params_file == TALKER_PARAMS
    assert talker.required and not talker_b.required
    assert talker_b.parameters == {"message": "inline", "rate_hz": 10.0}
    assert talker_b.remappings == {"chatter": "/chatter_b"}
    assert talker_b.env == {"CONTACT_GRAPH": "example_talker"}


def test_node_command_line(tmp_path):
    (tmp_path / "p.yaml").write_text("/**: {ros__parameters: {a: 1}}\n")
    path = write_graph(
        tmp_path,
        [
            {
                "name": "n",
                "executable": "./node.py",
                "args": ["--flag", 3],
                "namespace": "/robot",
                "parameters": {"rate_hz": 10.0, "camera": {"fps": 30, "name": "cam"}, "ids": [1, 2]},
                "params_file": "p.yaml",
                "remappings": {"chatter": "/other"},
            }
        ],
    )
    (tmp_path / "node.py").write_text("")
    spec = load_graph(path).nodes[0]
    assert spec.parameters == {"rate_hz": 10.0, "camera.fps": 30, "camera.name": "cam", "ids": [1, 2]}
    assert node_command(spec) == [
        sys.executable, str(tmp_path / "node.py"), "--flag", "3",
        "--ros-args", "-r", "__node:=n", "-r", "__ns:=/robot",
        "--params-file", str(tmp_path / "p.yaml"),
        "-p", "rate_hz:=10.0", "-p", "camera.fps:=30", "-p", "camera.name:=cam", "-p", "ids:=[1, 2]",
        "-r", "chatter:=/other",
    ]  # fmt: skip


@pytest.mark.parametrize(
    ("value", "text"),
    [(10, "10"), (1.5, "1.5"), (True, "true"), ("10", "'10'"), ("a b", "a b"), ("", "''"), ("x: y", "'x: y'"),
     ([1, 2], "[1, 2]"), (["a", "b"], "[a, b]")],
)  # fmt: skip
def test_parameter_values_are_written_as_ros_reads_them(value, text):
    assert parameter_text(value) == text
    assert yaml.safe_load(text) == value


def test_package_executable_is_found_like_ros2_run(tmp_path):
    prefix_exe = tmp_path / "prefix" / "lib" / "pkg" / "tool"
    path_exe = tmp_path / "bin" / "other"
    for exe in (prefix_exe, path_exe):
        exe.parent.mkdir(parents=True)
        exe.write_text("#!/bin/sh\n")
        exe.chmod(0o755)
    graph = write_graph(
        tmp_path,
        [{"name": "a", "package": "pkg", "executable": "tool"}, {"name": "b", "package": "x", "executable": "other"}],
    )
    environ = {"AMENT_PREFIX_PATH": str(tmp_path / "prefix"), "PATH": str(tmp_path / "bin")}
    a, b = load_graph(graph, environ=environ).nodes
    assert (a.path, b.path) == (prefix_exe, path_exe)
    assert node_command(a)[0] == str(prefix_exe)
    assert load_graph(graph, resolve_executables=False, environ={}).nodes[0].path is None


def test_overrides_win_and_add_parameters():
    graph = load_graph(EXAMPLE, ["talker_b.message:=hi", "talker.exit_after:=3", "talker.tag:='7'"])
    talker, talker_b = graph.nodes
    assert talker_b.parameters == {"message": "hi", "rate_hz": 10.0}
    assert talker.parameters == {"exit_after": 3, "tag": "7"}
    cmd = node_command(talker_b)
    assert cmd.index("--params-file") < cmd.index("message:=hi")  # later wins in ROS


def test_args_expand_environment_variables(tmp_path):
    path = tmp_path / "env.yaml"
    path.write_text(f"nodes: [{{name: a, executable: {TALKER}, args: [play, '${{BAG}}', '${{RATE:-1.0}}', "
                    "'x${BAG}y', '$HOME']}]\n")
    (node,) = load_graph(path, environ={"BAG": "/data/my bag", "PATH": ""}).nodes
    assert node.args == ("play", "/data/my bag", "1.0", "x/data/my bagy", "$HOME")  # only ${...} is expanded
    (node,) = load_graph(path, environ={"BAG": "b", "RATE": "0.5"}).nodes
    assert node.args[2] == "0.5"
    (node,) = load_graph(path, environ={"BAG": "b", "RATE": ""}).nodes
    assert node.args[2] == "1.0"  # empty counts as unset for a default, as in a shell
    with pytest.raises(GraphError) as info:
        load_graph(path, environ={})
    assert str(info.value).startswith(f"{path}: nodes[0] ('a'): 'args' names ${{BAG}}, but BAG is not set")


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("talker.message", "expected NODE.PARAM:=VALUE"),
        ("message:=x", "expected NODE.PARAM:=VALUE"),
        ("nobody.x:=1", "graph 'example_talker' has no node 'nobody'; nodes: talker, talker_b"),
        ("talker.x:={a: 1}", "parameter 'x' has an unsupported value"),
        ("talker.x:=[1, a]", "must be a list of values of one type"),
    ],
)
def test_override_errors(override, message):
    with pytest.raises(GraphError) as info:
        load_graph(EXAMPLE, [override])
    assert message in str(info.value)
    assert f"-p {override!r}" in str(info.value)


NODE = f"{{name: a, executable: {TALKER}}}"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[1, 2]", "a graph file is a mapping with a 'nodes' list, got list"),
        ("nodes: [", "not a valid YAML graph file"),
        ("graph: g\n", "'nodes' must be a non-empty list"),
        ("nodes: []", "'nodes' must be a non-empty list"),
        (f"grpah: g\nnodes: [{NODE}]", "unknown key 'grpah' (did you mean 'graph'?)"),
        (f"graph: g\ngraph: h\nnodes: [{NODE}]", "duplicate key 'graph'"),
        (f"env: {{A: [1]}}\nnodes: [{NODE}]", "env.A must be a string or number, got list"),
        ("nodes: [x]", "nodes[0]: must be a mapping"),
        (f"nodes: [{{name: a, executable: {TALKER}, paramters: {{}}}}]",
         "nodes[0] ('a'): unknown key 'paramters' (did you mean 'parameters'?)"),
        (f"nodes: [{NODE}, {{name: b, executable: {TALKER}}}, {NODE}]",
         "nodes[2]: duplicate node name 'a' (also nodes[0])"),
        (f"nodes: [{{name: 12, executable: {TALKER}}}]", "nodes[0]: 'name' must be a ROS node name"),
        (f"nodes: [{{name: 1abc, executable: {TALKER}}}]", "nodes[0] ('1abc'): 'name' must be a ROS node name"),
        (f"nodes: [{{name: a-b, executable: {TALKER}}}]", "nodes[0] ('a-b'): 'name' must be a ROS node name"),
        ("nodes: [{name: a}]", "nodes[0] ('a'): 'executable' is required"),
        ("nodes: [{name: a, executable: some_exe}]",
         "nodes[0] ('a'): 'package' is required for executable 'some_exe'"),
        ("nodes: [{name: a, package: pkg, executable: no_such_exe_7f3a}]",
         "nodes[0] ('a'): executable 'no_such_exe_7f3a' not found in lib/pkg of AMENT_PREFIX_PATH or on PATH"),
        ("nodes: [{name: a, executable: ./missing.py}]", "nodes[0] ('a'): executable './missing.py' not found"),
        ("nodes: [{name: a, executable: ./plain}]", "is not executable; chmod +x it, or name a .py script"),
        (f"nodes: [{{name: a, executable: {TALKER}, args: {{x: 1}}}}]", "'args' must be a list of strings"),
        (f"nodes: [{{name: a, executable: {TALKER}, namespace: robot}}]",
         "'namespace' must be an absolute ROS namespace such as /robot, got 'robot'"),
        (f"nodes: [{{name: a, executable: {TALKER}, parameters: [1]}}]", "'parameters' must be a mapping, got list"),
        (f"nodes: [{{name: a, executable: {TALKER}, parameters: {{ids: [1, x]}}}}]",
         "parameter 'ids' must be a list of values of one type"),
        (f"nodes: [{{name: a, executable: {TALKER}, parameters: {{x: null}}}}]", "parameter 'x' has no value"),
        (f"nodes: [{{name: a, executable: {TALKER}, params_file: nope.yaml}}]",
         "nodes[0] ('a'): params_file 'nope.yaml' not found (looked for"),
        (f"nodes: [{{name: a, executable: {TALKER}, params_file: list.yaml}}]",
         "params_file 'list.yaml' must hold a mapping of node names"),
        (f"nodes: [{{name: a, executable: {TALKER}, remappings: [a, b]}}]", "'remappings' must be a mapping"),
        (f"nodes: [{{name: a, executable: {TALKER}, required: maybe}}]", "'required' must be true or false"),
        (f"nodes: [{{name: a, executable: {TALKER}, env: {{X: {{y: 1}}}}}}]", "env.X must be a string or number"),
    ],
)  # fmt: skip
def test_validation_errors_name_the_file_and_the_entry(tmp_path, text, message):
    (tmp_path / "plain").write_text("not executable\n")
    (tmp_path / "list.yaml").write_text("[1, 2]\n")
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(GraphError) as info:
        load_graph(path)
    assert str(info.value).startswith(f"{path}: "), info.value
    assert message in str(info.value)


def test_missing_graph_file(tmp_path):
    with pytest.raises(GraphError, match="no such graph file"):
        load_graph(tmp_path / "none.yaml")


def test_cli_errors_exit_2_without_traceback(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("nodes: [{name: a, package: p, executable: no_such_exe_7f3a}]\n")
    for args in ([str(bad)], [str(EXAMPLE), "-p", "nobody.x:=1"], [str(EXAMPLE), "--shutdown-timeout", "0"]):
        run = subprocess.run(["contact_launch", *args], capture_output=True, text=True, timeout=30)
        assert run.returncode == 2, run
        assert run.stderr.startswith("contact_launch: error: "), run.stderr
        assert "Traceback" not in run.stderr + run.stdout
    assert str(bad) in subprocess.run(["contact_launch", str(bad)], capture_output=True, text=True).stderr


def test_dry_run_prints_the_exact_command_lines(capsys):
    assert main([str(EXAMPLE), "--dry-run", "-p", "talker.exit_after:=3"]) == 0
    lines = [line for line in capsys.readouterr().out.splitlines() if not line.startswith("#")]
    graph = load_graph(EXAMPLE, ["talker.exit_after:=3"])
    assert [shlex.split(line) for line in lines] == [
        ["env", "CONTACT_GRAPH=example_talker", *node_command(spec)] for spec in graph.nodes
    ]
    assert "exit_after:=3" in lines[0]


# --------------------------------------------------------------------------- ros2 launch routes


class _Recorded:
    """Base of the fake launch classes: keeps what it was constructed with."""

    def __init__(self, *args, **kwargs):
        self.args = args
        self.kwargs = kwargs


@pytest.fixture
def fake_launch_api(monkeypatch):
    """FAKE of the launch / launch_ros API surface that our launch files use (neither is installed here).

    Only the names and keyword signatures matter: constructors record their arguments, and
    ``Node`` refuses keywords launch_ros.actions.Node (and the ExecuteProcess it passes
    ``**kwargs`` to) would not accept, so a misspelt keyword fails here as it would there.
    """
    execute_process_kwargs = {"additional_env", "output", "on_exit", "cwd", "env", "prefix", "respawn",
                              "respawn_delay", "sigterm_timeout", "sigkill_timeout", "emulate_tty",
                              "log_cmd"}  # fmt: skip

    class Node(_Recorded):
        def __init__(self, *, executable, package=None, name=None, namespace=None, exec_name=None,
                     parameters=None, remappings=None, ros_arguments=None, arguments=None, **kwargs):  # fmt: skip
            unknown = set(kwargs) - execute_process_kwargs
            assert not unknown, f"launch_ros Node does not take {unknown}"
            given = dict(executable=executable, package=package, name=name, namespace=namespace,
                         exec_name=exec_name, parameters=parameters, remappings=remappings,
                         ros_arguments=ros_arguments, arguments=arguments)  # fmt: skip
            super().__init__(**{k: v for k, v in given.items() if v is not None}, **kwargs)

    class Shutdown(_Recorded):
        def __init__(self, *, reason="reason not given"):
            super().__init__(reason=reason)

    class LaunchDescription(_Recorded):
        def __init__(self, initial_entities=None):
            super().__init__()
            self.entities = list(initial_entities or [])

    class DeclareLaunchArgument(_Recorded):
        def __init__(self, name, *, default_value=None, description=None, choices=None):
            super().__init__(name, default_value=default_value, description=description)
            self.name = name

    class OpaqueFunction(_Recorded):
        def __init__(self, *, function, args=None, kwargs=None):
            super().__init__(function=function)
            self.function = function

    class LaunchConfiguration(_Recorded):
        def __init__(self, variable_name, *, default=None):
            super().__init__(variable_name)
            self.variable_name = variable_name

        def perform(self, context):
            return context.launch_configurations[self.variable_name]

    api = types.SimpleNamespace(Node=Node, Shutdown=Shutdown, LaunchDescription=LaunchDescription,
                                DeclareLaunchArgument=DeclareLaunchArgument, OpaqueFunction=OpaqueFunction,
                                LaunchConfiguration=LaunchConfiguration)  # fmt: skip
    modules = {
        "launch": {"LaunchDescription": LaunchDescription},
        "launch.actions": {"Shutdown": Shutdown, "DeclareLaunchArgument": DeclareLaunchArgument,
                           "OpaqueFunction": OpaqueFunction},
        "launch.substitutions": {"LaunchConfiguration": LaunchConfiguration},
        "launch_ros": {},
        "launch_ros.actions": {"Node": Node},
    }  # fmt: skip
    for name, attrs in modules.items():
        module = types.ModuleType(name, "FAKE for tests: not the real launch/launch_ros")
        module.__dict__.update(attrs)
        monkeypatch.setitem(sys.modules, name, module)
    monkeypatch.setattr(sys.modules["launch"], "actions", sys.modules["launch.actions"], raising=False)
    monkeypatch.setattr(sys.modules["launch"], "substitutions", sys.modules["launch.substitutions"], raising=False)
    monkeypatch.setattr(sys.modules["launch_ros"], "actions", sys.modules["launch_ros.actions"], raising=False)
    return api


def _run_generated(source: str, file: Path):
    ast.parse(source)
    namespace = {"__file__": str(file), "__name__": "generated_launch"}
    exec(compile(source, str(file), "exec"), namespace)
    return namespace["generate_launch_description"]()


def _shutdown_reasons(nodes) -> list:
    return [n.kwargs.pop("on_exit").kwargs["reason"] if "on_exit" in n.kwargs else None for n in nodes]


def test_generated_launch_file_matches_the_yaml(fake_launch_api):
    raw = yaml.safe_load(EXAMPLE.read_text())
    graph = load_graph(EXAMPLE, ["talker.exit_after:=3"])
    # Written into config/graphs: the paths inside the repository become relative to the file.
    source = generate_launch_source(graph, relative_to=GENERIC_LAUNCH.parent)
    assert "os.path.join(HERE, '../../test/contact_common/fixtures/talker_node.py')" in source
    description = _run_generated(source, GENERIC_LAUNCH.parent / "example_talker.launch.py")
    nodes = description.entities
    assert all(isinstance(n, fake_launch_api.Node) for n in nodes)
    assert _shutdown_reasons(nodes) == ["required node 'talker' exited", None]
    env = {"additional_env": raw["env"], "output": "screen"}
    first, second = raw["nodes"]
    assert [n.kwargs for n in nodes] == [
        {"executable": sys.executable, "name": first["name"], "namespace": first["namespace"],
         "arguments": [str(TALKER)], "parameters": [str(TALKER_PARAMS), {"exit_after": 3}], **env},
        {"executable": sys.executable, "name": second["name"], "arguments": [str(TALKER)],
         "parameters": [str(TALKER_PARAMS), second["parameters"]],
         "remappings": list(second["remappings"].items()), **env},
    ]  # fmt: skip


def test_generated_launch_file_for_package_and_file_executables(tmp_path, fake_launch_api):
    tool = tmp_path / "tool.sh"
    tool.write_text("#!/bin/sh\n")
    tool.chmod(tool.stat().st_mode | stat.S_IXUSR)
    path = write_graph(
        tmp_path,
        [
            {"name": "player", "package": "contact_common", "executable": "contact_bag", "args": ["play", "x"]},
            {"name": "tool", "executable": "./tool.sh", "required": False, "env": {"A": 1}},
        ],
    )
    graph = load_graph(path, resolve_executables=False)
    source = generate_launch_source(graph)  # no relative_to: absolute paths, no os import
    assert "import os" not in source and "import sys" not in source
    nodes = _run_generated(source, tmp_path / "x.launch.py").entities
    assert _shutdown_reasons(nodes) == ["required node 'player' exited", None]
    assert [n.kwargs for n in nodes] == [
        {"package": "contact_common", "executable": "contact_bag", "name": "player", "arguments": ["play", "x"],
         "output": "screen"},
        {"executable": str(tool), "name": "tool", "additional_env": {"A": "1"}, "output": "screen"},
    ]  # fmt: skip


def test_generic_launch_file_builds_the_same_nodes_from_the_yaml(fake_launch_api):
    namespace = runpy.run_path(str(GENERIC_LAUNCH))
    description = namespace["generate_launch_description"]()
    declared = {e.name for e in description.entities if isinstance(e, fake_launch_api.DeclareLaunchArgument)}
    assert declared == {"graph", "params"}
    (opaque,) = [e for e in description.entities if isinstance(e, fake_launch_api.OpaqueFunction)]
    # A bare file name is found beside graph.launch.py; any other path is taken as it is.
    assert namespace["_graph_file"]("demo.yaml") == str(GENERIC_LAUNCH.parent / "demo.yaml")
    context = types.SimpleNamespace(launch_configurations={"graph": str(EXAMPLE), "params": "talker.exit_after:=3"})
    at_launch = opaque.function(context)
    graph = load_graph(EXAMPLE, ["talker.exit_after:=3"])
    generated = _run_generated(generate_launch_source(graph), Path("/nowhere/x.launch.py")).entities
    assert _shutdown_reasons(at_launch) == _shutdown_reasons(generated)
    assert [n.kwargs for n in at_launch] == [n.kwargs for n in generated]
    assert [n.kwargs for n in at_launch] == [node_kwargs(spec) for spec in graph.nodes]


def test_generate_launch_cli_writes_a_parseable_file(tmp_path, capsys):
    out = tmp_path / "sub" / "example.launch.py"
    assert main([str(EXAMPLE), "--generate-launch", str(out)]) == 0
    tree = ast.parse(out.read_text())
    assert any(isinstance(n, ast.FunctionDef) and n.name == "generate_launch_description" for n in tree.body)
    assert f"wrote {out}" in capsys.readouterr().out


# --------------------------------------------------------------------------- supervisor, plain processes


def test_output_is_prefixed_and_a_required_node_finishing_ends_the_graph_with_0(tmp_path, launch):
    graph = write_graph(
        tmp_path,
        [
            {"name": "sleeper", "executable": script(tmp_path, "sleeper", SLEEPER), "required": False},
            {"name": "echo", "executable": script(tmp_path, "echo", ECHO)},
        ],
    )
    proc = launch("contact_launch", graph, "--log-dir", tmp_path / "logs")
    assert proc.wait(20) == 0, proc.output()
    out = proc.output()
    assert "[echo] out line" in out and "[echo] err line" in out
    assert "node 'echo' exited with code 0" in out
    assert "node 'sleeper' exited with code 0" in out  # stopped by SIGINT
    assert (tmp_path / "logs" / "echo.log").read_text().splitlines() in (
        ["out line", "err line"], ["err line", "out line"]
    )  # fmt: skip
    assert gone(int((tmp_path / "logs" / "sleeper.pid").read_text()))


def test_a_node_still_starting_is_signalled_only_once_it_has_started(tmp_path, launch):
    # The required node ends at once, while the other is still starting: before it runs its own code a
    # SIGINT would end it with a traceback and exit 1 (seen: SIGINT during site's imports).
    graph = write_graph(
        tmp_path,
        [
            {"name": "slow", "executable": script(tmp_path, "slow", SLOW_STARTER), "required": False},
            {"name": "echo", "executable": script(tmp_path, "echo", ECHO)},
        ],
    )
    proc = launch("contact_launch", graph)
    assert proc.wait(30) == 0, proc.output()
    out = proc.output()
    assert "waiting for 'slow' to finish starting before stopping" in out
    assert "[slow] ready" in out and "node 'slow' exited with code 0" in out


def test_a_ros_node_stopped_right_after_its_start_stops_cleanly(tmp_path, launch):
    # run_node reports its start (CONTACT_READY_FD) once SIGINT is an orderly stop; the supervisor waits
    # for that, so the talker is not interrupted while it imports rclpy.
    graph = write_graph(
        tmp_path,
        [
            {"name": "talker", "executable": str(TALKER), "required": False},
            {"name": "echo", "executable": script(tmp_path, "echo", ECHO)},
        ],
    )
    proc = launch("contact_launch", graph)
    assert proc.wait(30) == 0, proc.output()
    assert "node 'talker' exited with code 0" in proc.output()


def test_a_program_that_never_reports_its_start_is_stopped_after_the_start_grace(tmp_path, launch):
    graph = write_graph(
        tmp_path,
        [
            {"name": "mute", "executable": script(tmp_path, "mute", MUTE), "required": False},
            {"name": "echo", "executable": script(tmp_path, "echo", ECHO)},
        ],
    )
    proc = launch("contact_launch", graph, "--start-grace", "1.5")
    assert proc.wait(30) == 0, proc.output()
    out = proc.output()
    assert "waiting for 'mute' to finish starting before stopping" in out
    assert "node 'mute' exited with code 0" in out


def test_start_grace_must_not_be_negative(tmp_path, capsys):
    graph = write_graph(tmp_path, [{"name": "echo", "executable": script(tmp_path, "echo", ECHO)}])
    assert main([str(graph), "--start-grace", "-1"]) == 2
    assert "--start-grace must not be negative" in capsys.readouterr().err


def test_stop_escalates_to_sigterm_then_sigkill_of_the_group(tmp_path, launch):
    graph = write_graph(tmp_path, [{"name": "stubborn", "executable": script(tmp_path, "stubborn", STUBBORN)}])
    proc = launch("contact_launch", graph, "--shutdown-timeout", "0.3", "--log-dir", tmp_path / "logs")
    wait_for_output(proc, "[stubborn] ready")
    helper = int(proc.output().split("[stubborn] ready ")[1].split()[0])
    proc.send(signal.SIGINT)
    assert proc.wait(20) == 1, proc.output()
    out = proc.output()
    assert "sending SIGINT to 'stubborn'" in out
    assert "'stubborn' still running after 0.3 s: sending SIGTERM" in out
    assert "'stubborn' still running after 0.3 s: sending SIGKILL" in out
    assert "node 'stubborn' exited with code -9 (killed by SIGKILL)" in out
    assert gone(int((tmp_path / "logs" / "stubborn.pid").read_text()))
    wait_until(lambda: gone(helper), 5.0, "the node's helper process to go")


def test_processes_a_node_leaves_in_its_group_are_killed(tmp_path, launch):
    graph = write_graph(tmp_path, [{"name": "leaver", "executable": script(tmp_path, "leaver", LEAVER)}])
    proc = launch("contact_launch", graph)
    wait_for_output(proc, "[leaver] ready")
    helper = int(proc.output().split("[leaver] ready ")[1].split()[0])
    proc.send(signal.SIGTERM)
    assert proc.wait(20) == 1, proc.output()
    assert "node 'leaver' exited with code 0" in proc.output()
    assert f"node 'leaver' left 1 process(es) in its group ({helper}): sending SIGKILL" in proc.output()
    wait_until(lambda: gone(helper), 5.0, "the left-over process to go")


def test_a_node_that_cannot_be_spawned_stops_the_others_and_exits_2(tmp_path, launch):
    bad = tmp_path / "bad"
    bad.write_text("#!/no/such/interpreter\n")
    bad.chmod(0o755)
    sleeper = {"name": "sleeper", "executable": script(tmp_path, "sleeper", SLEEPER)}
    graph = write_graph(tmp_path, [sleeper, {"name": "bad", "executable": "./bad"}])
    proc = launch("contact_launch", graph, "--log-dir", tmp_path / "logs")
    assert proc.wait(20) == 2, proc.output()
    assert "cannot start node 'bad'" in proc.output()
    assert gone(int((tmp_path / "logs" / "sleeper.pid").read_text()))


def test_nodes_get_sigterm_when_contact_launch_is_killed(tmp_path, launch):
    graph = write_graph(tmp_path, [{"name": "sleeper", "executable": script(tmp_path, "sleeper", SLEEPER)}])
    proc = launch("contact_launch", graph, "--log-dir", tmp_path / "logs")
    wait_for_output(proc, "[sleeper] ready")
    pid = int((tmp_path / "logs" / "sleeper.pid").read_text())
    proc.send(signal.SIGKILL)
    proc.wait(10)
    wait_until(lambda: gone(pid), 10.0, "the orphaned node to get its parent-death SIGTERM")


# --------------------------------------------------------------------------- supervisor, ROS nodes


def talker(name: str, required: bool = True, **parameters) -> dict:
    return {"name": name, "package": "contact_common", "executable": str(TALKER), "required": required,
            "parameters": parameters, "remappings": {"chatter": f"/bringup_{name}"}}  # fmt: skip


@pytest.mark.dds
def test_two_talkers_come_up_as_described_and_sigint_stops_all(ros, launch, tmp_path):
    from std_msgs.msg import String

    demo = ros.subscribe(String, "/demo/chatter")
    other = ros.subscribe(String, "/chatter_b")
    logs = tmp_path / "logs"
    proc = launch("contact_launch", EXAMPLE, "--log-dir", logs, "-p", "talker_b.message:=overridden")
    ros.wait_for_node("talker")
    ros.wait_for_node("talker_b")
    assert ("talker", "/demo") in ros.node.get_node_names_and_namespaces()
    ros.wait_for_publishers("/demo/chatter")
    ros.wait_for_publishers("/chatter_b")
    ros.wait_until(
        lambda: "/chatter_b" in dict(ros.node.get_publisher_names_and_types_by_node("talker_b", "/")),
        10.0,
        "talker_b's publisher on /chatter_b",
    )
    assert "/chatter" not in dict(ros.node.get_publisher_names_and_types_by_node("talker_b", "/"))
    assert demo.wait_for(2)[-1].data.startswith("from_file ")  # its params file
    assert other.wait_for(2)[-1].data.startswith("overridden ")  # -p wins over inline and file
    out = proc.output()
    assert "[talker] " in out and "[talker_b] " in out
    pids = [int((logs / f"{name}.pid").read_text()) for name in ("talker", "talker_b")]

    proc.send(signal.SIGINT)
    assert proc.wait(20) == 0, proc.output()
    assert "node 'talker' exited with code 0" in proc.output()
    assert "node 'talker_b' exited with code 0" in proc.output()
    assert all(gone(pid) for pid in pids)


@pytest.mark.dds
def test_a_required_node_failing_stops_the_graph_with_exit_1(launch, tmp_path):
    graph = write_graph(
        tmp_path, [talker("keeper"), talker("failing", rate_hz=5.0, exit_after=5, exit_code=3)], graph="failing"
    )
    proc = launch("contact_launch", graph, "--log-dir", tmp_path / "logs")
    assert proc.wait(30) == 1, proc.output()
    out = proc.output()
    assert "node 'failing' exited with code 3" in out
    assert "required node 'failing' has ended: stopping the graph" in out
    assert "    sent 5 messages: exiting with code 3" in out  # its last lines
    assert gone(int((tmp_path / "logs" / "keeper.pid").read_text()))


@pytest.mark.dds
def test_a_non_required_node_dying_leaves_the_graph_running(ros, launch, tmp_path):
    from std_msgs.msg import String

    steady = ros.subscribe(String, "/bringup_steady")
    graph = write_graph(tmp_path, [talker("steady"), talker("flaky", required=False, exit_after=3, exit_code=3)])
    proc = launch("contact_launch", graph)
    wait_for_output(proc, "node 'flaky' exited with code 3 (not required: the others keep running)", timeout=20)
    ros.wait_for_publishers("/bringup_steady")
    received = len(steady)
    steady.wait_for(received + 3)
    assert proc.alive()
    proc.send(signal.SIGINT)
    assert proc.wait(20) == 0, proc.output()
    assert "node 'steady' exited with code 0" in proc.output()


def test_prefixes_are_coloured_on_a_terminal(tmp_path):
    graph = load_graph(write_graph(tmp_path, [{"name": "echo", "executable": script(tmp_path, "echo", ECHO)}]))
    out, err = io.StringIO(), io.StringIO()
    assert Supervisor(graph, stdout=out, stderr=err, colour=True).run() == 0
    assert "\033[36m[echo]\033[0m out line\n" in out.getvalue()
    assert "\033[36m[echo]\033[0m err line\n" in err.getvalue()
    assert "\033[1m[contact_launch]\033[0m node 'echo' exited with code 0" in err.getvalue()


@pytest.mark.parametrize("path", sorted((ROOT / "config" / "graphs").glob("*.yaml")),
                         ids=lambda p: p.name)
def test_every_shipped_graph_loads_and_its_executables_exist(path):
    graph = load_graph(path)
    assert graph.nodes and all(node.path for node in graph.nodes)
