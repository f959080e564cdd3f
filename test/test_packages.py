"""Every package is a ROS 2 package whose core needs no ROS, and every executable behaves.

- each package (and its ``core``) imports without DDS; ``core`` modules never import rclpy;
- every console script answers ``--help`` with usage and exit 0, without a participant;
- every node executable starts, appears in the graph under its declared name, and stops
  cleanly (exit 0) on SIGINT.
"""

from __future__ import annotations

import importlib
import importlib.metadata as md
import os
import pkgutil
import signal
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from contact_common.testing import unique_node_name

ROOT = Path(__file__).resolve().parents[1]
PY_PACKAGES = ["contact_common", "contact_perception", "contact_planner", "contact_net", "hand_controller",
               "sim_bridge", "contact_description", "contact_geometry"]


def console_scripts() -> list[md.EntryPoint]:
    eps = [ep for ep in md.entry_points(group="console_scripts") if ep.value.split(".")[0] in PY_PACKAGES]
    return sorted(eps, key=lambda ep: ep.name)


def node_scripts() -> list[md.EntryPoint]:
    """Entry points whose module declares a single node (``INTERFACE``)."""
    return [ep for ep in console_scripts() if hasattr(importlib.import_module(ep.module), "INTERFACE")]


def core_modules(package: str) -> list[str]:
    try:
        core = importlib.import_module(f"{package}.core")
    except ModuleNotFoundError:
        return []
    return [f"{package}.core"] + [m.name for m in pkgutil.walk_packages(core.__path__, f"{package}.core.")]


@pytest.mark.parametrize("package", [*PY_PACKAGES, "contact_interfaces"])
def test_package_xml_is_format_3(package):
    root = ET.parse(ROOT / "src" / package / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == package
    build_type = root.find("export/build_type").text
    assert build_type == ("ament_cmake" if package == "contact_interfaces" else "ament_python")
    if build_type == "ament_python":
        cfg = (ROOT / "src" / package / "setup.cfg").read_text()
        assert f"install_scripts=$base/lib/{package}" in cfg  # where `ros2 run` looks
        assert (ROOT / "src" / package / "resource" / package).exists()


@pytest.mark.parametrize("package", PY_PACKAGES)
def test_package_and_core_import_without_dds(package):
    mods = [package, *core_modules(package)]
    code = (
        "import importlib, sys\n"
        f"for m in {mods!r}:\n"
        "    importlib.import_module(m)\n"
        f"core = [m for m in {mods!r} if '.core' in m]\n"
        "if core and 'rclpy' in sys.modules:\n"
        "    raise SystemExit('a core module imported rclpy')\n"
    )
    env = dict(os.environ, RMW_IMPLEMENTATION="rmw_that_does_not_exist")  # any participant would fail
    result = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr


def test_there_are_executables():
    names = {ep.name for ep in console_scripts()}
    assert {"contact_bag", "contact_launch", "rgbd_to_cloud_node"} <= names


@pytest.mark.parametrize("ep", console_scripts(), ids=lambda ep: ep.name)
def test_help(ep):
    # --help must not need DDS: with a domain id Fast DDS rejects (> 232) no participant can be made.
    env = dict(os.environ, ROS_DOMAIN_ID="250")
    result = subprocess.run([ep.name, "--help"], env=env, capture_output=True, text=True, timeout=60)
    assert result.returncode == 0, result.stderr
    assert "usage" in result.stdout.lower()
    assert "Traceback" not in result.stderr


@pytest.mark.dds
@pytest.mark.parametrize("ep", node_scripts(), ids=lambda ep: ep.name)
def test_node_starts_and_stops_cleanly(ep, ros, launch):
    interface = importlib.import_module(ep.module).INTERFACE
    assert interface.executable == ep.name
    # A name of its own: a node of the default name from an earlier test can stay in the DDS graph
    # until its participant's lease runs out (20 s when its goodbye was lost), and seeing that one
    # would send SIGINT before this process has even installed its handlers.
    name = unique_node_name(interface.node_name)
    proc = launch(ep.name, node_name=name)
    ros.wait_for_node(name, timeout=20)
    proc.send(signal.SIGINT)
    assert proc.wait(15) == 0, proc.output()
    assert "Traceback" not in proc.output()
