"""The project's Fast DDS profiles: Fast DDS parses them without an error, and every service's response writer
waits long enough for a just-discovered client (a response sent before the client's response reader is matched
is dropped by rmw_fastrtps, and with the 100 ms default that happened on loaded machines: an action goal
accepted but never answered)."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

from contact_common.testing import isolated_env, repo_root

PROFILES = sorted((repo_root() / "config" / "dds").glob("fastdds_*.xml"))
NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
SERVE = """
import rclpy
from rclpy.node import Node
from rcl_interfaces.srv import GetParameters
rclpy.init()
node = Node("profile_check")
node.create_service(GetParameters, "profile_check", lambda request, response: response)
node.destroy_node()
rclpy.shutdown()
print("served")
"""


def test_both_discovery_ranges_have_a_profile():
    assert [p.name for p in PROFILES] == ["fastdds_localhost.xml", "fastdds_network.xml"]


@pytest.mark.parametrize("profile", PROFILES, ids=lambda p: p.stem)
def test_service_response_writers_wait_seconds_for_the_client(profile):
    writers = ET.parse(profile).getroot().findall("f:profiles/f:data_writer[@profile_name='service']", NS)
    assert len(writers) == 1, "rmw_fastrtps looks up a data_writer profile named 'service' for response writers"
    wait = writers[0].find("f:qos/f:reliability/f:max_blocking_time", NS)
    seconds = int(wait.findtext("f:sec", "0", NS)) + int(wait.findtext("f:nanosec", "0", NS)) * 1e-9
    assert seconds >= 2.0


@pytest.mark.dds
@pytest.mark.parametrize("profile", PROFILES, ids=lambda p: p.stem)
def test_fast_dds_loads_the_profile_without_an_error(profile, ros_domain):
    env = isolated_env(ros_domain)
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(profile)
    run = subprocess.run([sys.executable, "-c", SERVE], env=env, capture_output=True, text=True, timeout=60)
    output = run.stdout + run.stderr
    assert run.returncode == 0 and "served" in run.stdout, output
    assert "XMLPARSER" not in output and "Error" not in output, output
