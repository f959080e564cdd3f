"""Every package.xml declares what its Python code imports, and declares no library it does not import.

Each import of a package's modules (``ast``: top-level and in-function imports alike) is mapped to what a
package.xml names it by, in one table (:data:`KEYS`): a rosdep key (``python3-numpy``, ``pinocchio``) or a ROS
package, which must be an ``exec_depend`` (or ``depend``); or, for a library with no usable rosdep key, its pip
distribution, which must be listed in the package.xml's ``pip-only`` comment and pinned in
``requirements/constraints.txt``. Modules of a ``testing`` subpackage (or a ``testing.py``) are fixtures: a
``test_depend`` satisfies their imports. An import missing from the table fails too — add it there.
"""

from __future__ import annotations

import ast
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PY_PACKAGES = ["contact_common", "contact_perception", "contact_planner", "contact_net", "hand_controller",
               "sim_bridge", "contact_description", "contact_geometry"]

# ROS packages: imported under their own name.
ROS = {"rclpy", "rcl_interfaces", "builtin_interfaces", "action_msgs", "std_msgs", "std_srvs", "geometry_msgs",
       "sensor_msgs", "nav_msgs", "trajectory_msgs", "control_msgs", "tf2_msgs", "rosgraph_msgs", "launch",
       "launch_ros", "contact_interfaces", *PY_PACKAGES}
# Import name → rosdep key (system packages), or "pip:<distribution>" where there is no usable rosdep key.
KEYS = {
    **{name: name for name in ROS},
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "yaml": "python3-yaml",
    "ruamel": "python3-ruamel.yaml",
    "torch": "python3-torch",
    "numba": "python3-numba",
    "matplotlib": "python3-matplotlib",
    "tqdm": "python3-tqdm",
    "cv2": "python3-opencv",
    "open3d": "python3-open3d",
    "pytest": "python3-pytest",
    "pinocchio": "pinocchio",
    "ompl": "ompl",
    "dynamixel_sdk": "dynamixel_sdk",
    "fcl": "pip:python-fcl",
    "pybullet": "pip:pybullet",
    "pybullet_data": "pip:pybullet",
    "trimesh": "pip:trimesh",
    "transformers": "pip:transformers",
    "rosbags": "pip:rosbags",
    "lz4": "pip:lz4",
    "backports": "pip:backports-zstd",
    "safetensors": "pip:safetensors",
    "ray": "pip:ray",
    "manifold3d": "pip:manifold3d",
    "coacd": "pip:coacd",
    "cvxpy": "pip:cvxpy",
    "threadpoolctl": "pip:threadpoolctl",
    "hypothesis": "pip:hypothesis",
}
STDLIB = set(sys.stdlib_module_names)


def normalized(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def imports(package: str) -> dict[str, set[str]]:
    """Third-party and project imports of ``src/<package>/<package>/``: top-level name → importing modules."""
    base = ROOT / "src" / package / package
    out: dict[str, set[str]] = {}
    for path in sorted(base.rglob("*.py")):
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top not in STDLIB and top != package:
                    out.setdefault(top, set()).add(str(path.relative_to(base)))
    return out


def declared(package: str) -> tuple[set[str], set[str], set[str]]:
    """(runtime keys, test keys, pip-only distributions) of a package.xml."""
    text = (ROOT / "src" / package / "package.xml").read_text()
    root = ET.fromstring(text)
    runtime = {e.text.strip() for e in root if e.tag in ("exec_depend", "depend")}
    test = {e.text.strip() for e in root if e.tag == "test_depend"}
    pip: set[str] = set()
    for comment in re.findall(r"<!--(.*?)-->", text, re.S):
        if m := re.match(r"\s*pip-only[^:]*:(.*)", comment, re.S):
            pip |= {normalized(n) for n in re.split(r"[,\s]+", m.group(1)) if n}
    return runtime, test, pip


def is_fixture(module: str) -> bool:
    parts = Path(module).with_suffix("").parts
    return "testing" in parts


def pinned() -> set[str]:
    lines = (ROOT / "requirements" / "constraints.txt").read_text().splitlines()
    return {normalized(line.split("==")[0]) for line in lines if "==" in line and not line.startswith("#")}


@pytest.mark.parametrize("package", PY_PACKAGES)
def test_every_import_is_declared(package):
    runtime, test, pip = declared(package)
    problems = []
    for name, modules in sorted(imports(package).items()):
        if name not in KEYS:
            problems.append(f"import {name} ({', '.join(sorted(modules))}): not in KEYS of this test; add its key")
            continue
        key = KEYS[name]
        where = ", ".join(sorted(modules))
        if key.startswith("pip:"):
            if normalized(key[4:]) not in pip:
                problems.append(f"import {name} ({where}): {key[4:]} missing from the package.xml's pip-only comment")
            continue
        allowed = runtime | test if all(is_fixture(m) for m in modules) else runtime
        if key not in allowed:
            problems.append(f"import {name} ({where}): <exec_depend>{key}</exec_depend> missing")
    assert not problems, f"src/{package}/package.xml:\n  " + "\n  ".join(problems)


@pytest.mark.parametrize("package", PY_PACKAGES)
def test_no_library_is_declared_that_is_not_imported(package):
    runtime, _test, pip = declared(package)
    used = {KEYS.get(name, "") for name in imports(package)}
    libraries = {k for k in runtime if k not in ROS}  # ROS packages may be served through another package
    unused = sorted(libraries - used)
    unused += sorted(f"pip-only {d}" for d in pip - {normalized(k[4:]) for k in used if k.startswith("pip:")})
    assert not unused, f"src/{package}/package.xml declares what no module imports: {unused}"


@pytest.mark.parametrize("package", PY_PACKAGES)
def test_pip_only_libraries_are_pinned(package):
    _runtime, _test, pip = declared(package)
    missing = sorted(pip - pinned())
    assert not missing, f"pip-only in src/{package}/package.xml but not in requirements/constraints.txt: {missing}"


@pytest.mark.parametrize("package", PY_PACKAGES)
def test_setup_py_and_package_xml_say_the_same(package):
    tree = ast.parse((ROOT / "src" / package / "setup.py").read_text())
    (call,) = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "setup"]
    (setup_description,) = [ast.literal_eval(k.value) for k in call.keywords if k.arg == "description"]
    xml_description = ET.parse(ROOT / "src" / package / "package.xml").getroot().findtext("description")
    assert " ".join(setup_description.split()) == " ".join(xml_description.split())
