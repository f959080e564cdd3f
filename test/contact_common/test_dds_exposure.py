"""DDS stays on this host by default: what ``env.sh`` and the test harness set, what the localhost Fast DDS profile
allows, and what a participant started that way does on the network (its listening sockets, the RTPS datagrams on
every interface). A participant on another host cannot be run here, so the test is of the environment and of this
host's side of the wire."""

from __future__ import annotations

import os
import socket
import struct
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET
from collections import Counter
from pathlib import Path

import pytest

from contact_common.testing import isolated_env, repo_root

NS = {"f": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
DDS_DIR = repo_root() / "config" / "dds"
TALK = """
import sys, time
import rclpy
from std_msgs.msg import String
rclpy.init()
node = rclpy.create_node(sys.argv[1])
got = []
if sys.argv[1] == "talker":
    pub = node.create_publisher(String, "exposure_check", 10)
else:
    node.create_subscription(String, "exposure_check", lambda m: got.append(m.data), 10)
end = time.monotonic() + float(sys.argv[2])
while time.monotonic() < end:
    if sys.argv[1] == "talker":
        pub.publish(String(data="x"))
    rclpy.spin_once(node, timeout_sec=0.05)
print("received", len(got))
"""


def sourced_env(extra: dict[str, str]) -> dict[str, str]:
    """The environment ``. env.sh`` leaves, from this one without any ROS / Fast DDS variable plus ``extra``."""
    base = {k: v for k, v in os.environ.items() if not k.startswith(("ROS_", "FASTRTPS_", "FASTDDS_"))}
    base.update(extra)
    run = subprocess.run(["bash", "-c", f". {repo_root()}/env.sh && env -0"], env=base, capture_output=True,
                         timeout=60)
    assert run.returncode == 0, run.stderr.decode()
    return dict(item.split("=", 1) for item in run.stdout.decode().split("\0") if "=" in item)


def test_env_sh_keeps_dds_on_loopback_unless_asked():
    env = sourced_env({})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(
        DDS_DIR / "fastdds_localhost.xml")
    assert "ROS_STATIC_PEERS" not in env
    subnet = sourced_env({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"})  # a robot and its workstation: asked for
    assert subnet["FASTRTPS_DEFAULT_PROFILES_FILE"] == str(DDS_DIR / "fastdds_network.xml")
    own = sourced_env({"FASTRTPS_DEFAULT_PROFILES_FILE": "/etc/my_profile.xml"})  # a profile of one's own is kept
    assert own["FASTRTPS_DEFAULT_PROFILES_FILE"] == "/etc/my_profile.xml"
    assert own["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"


def test_the_harness_forces_loopback_whatever_the_caller_set():
    env = isolated_env(7, {"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROS_STATIC_PEERS": "192.0.2.9",
                           "FASTRTPS_DEFAULT_PROFILES_FILE": str(DDS_DIR / "fastdds_network.xml")})
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and "ROS_STATIC_PEERS" not in env
    assert env["FASTRTPS_DEFAULT_PROFILES_FILE"] == env["FASTDDS_DEFAULT_PROFILES_FILE"] == str(
        DDS_DIR / "fastdds_localhost.xml")


def test_the_localhost_profile_has_only_loopback_udp():
    root = ET.parse(DDS_DIR / "fastdds_localhost.xml").getroot()
    participants = root.findall("f:profiles/f:participant", NS)
    assert [p.get("is_default_profile") for p in participants] == ["true"]
    rtps = participants[0].find("f:rtps", NS)
    assert rtps.findtext("f:useBuiltinTransports", None, NS) == "false"  # the built-ins listen on every interface
    used = {t.text for t in rtps.findall("f:userTransports/f:transport_id", NS)}
    descriptors = {d.findtext("f:transport_id", None, NS): d for d in
                   root.findall("f:profiles/f:transport_descriptors/f:transport_descriptor", NS)}
    assert used <= set(descriptors)
    kinds = Counter(descriptors[t].findtext("f:type", None, NS) for t in used)
    assert set(kinds) <= {"SHM", "UDPv4"} and kinds["UDPv4"] >= 1  # no TCP, no UDPv6
    for t in used:
        if descriptors[t].findtext("f:type", None, NS) == "UDPv4":
            whitelist = [a.text for a in descriptors[t].findall("f:interfaceWhiteList/f:address", NS)]
            assert whitelist == ["127.0.0.1"], f"transport {t} may use {whitelist or 'every interface'}"


# ------------------------------------------------------------------------------------------ on the wire


def rtps_ports(domain: int) -> range:
    """The UDP ports of a domain's RTPS locators (port base 7400, domain gain 250: discovery and user traffic,
    multicast and unicast, every participant index)."""
    return range(7400 + 250 * domain, 7400 + 250 * (domain + 1))


def listening_addresses(pid: int, ports: range) -> set[tuple[str, int]]:
    """(local address, port) of the process's UDP sockets on ``ports`` (IPv6 ones as hex)."""
    inodes = set()
    for fd in Path(f"/proc/{pid}/fd").iterdir():
        try:
            link = os.readlink(fd)
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    found = set()
    for table in ("udp", "udp6"):
        for line in Path(f"/proc/{pid}/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            address, port = fields[1].split(":")
            if fields[9] in inodes and int(port, 16) in ports:
                ip = socket.inet_ntoa(struct.pack("<I", int(address, 16))) if table == "udp" else address
                found.add((ip, int(port, 16)))
    return found


class RtpsSniffer:
    """Counts RTPS datagrams (UDP payloads starting "RTPS") to or from ``ports``, per interface, on every interface of
    this host, in both directions (an AF_PACKET socket: needs CAP_NET_RAW)."""

    def __init__(self, ports: range) -> None:
        self.ports = ports
        self.counts: Counter = Counter()
        self._sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(0x0003))
        self._sock.settimeout(0.1)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def __enter__(self) -> RtpsSniffer:
        self._thread.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._sock.close()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                frame, where = self._sock.recvfrom(65535)
            except TimeoutError:
                continue
            udp = _udp_payload(frame)
            if udp is not None and (udp[0] in self.ports or udp[1] in self.ports) and udp[2][:4] == b"RTPS":
                self.counts[where[0]] += 1


def _udp_payload(frame: bytes) -> tuple[int, int, bytes] | None:
    """(source port, destination port, payload) of an Ethernet frame carrying UDP over IPv4 or IPv6."""
    ethertype = int.from_bytes(frame[12:14], "big")
    if ethertype == 0x0800 and len(frame) > 34 and frame[23] == 17:
        start = 14 + (frame[14] & 0x0F) * 4
    elif ethertype == 0x86DD and len(frame) > 62 and frame[20] == 17:
        start = 54
    else:
        return None
    src, dst = struct.unpack_from("!HH", frame, start)
    return src, dst, frame[start + 8:]


def exchange(env: dict[str, str], seconds: float, check_sockets) -> int:
    """A talker and a listener in two processes for ``seconds``; returns what the listener received. Calls
    ``check_sockets(pid)`` on the talker while both run, until it returns something."""
    procs = [subprocess.Popen([sys.executable, "-c", TALK, role, str(seconds)], env=env, stdout=subprocess.PIPE,
                              text=True) for role in ("talker", "listener")]
    deadline = time.monotonic() + seconds
    while not check_sockets(procs[0].pid) and time.monotonic() < deadline:  # until its participant exists
        time.sleep(0.1)
    outs = [p.communicate(timeout=seconds + 60)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    return int(outs[1].split()[-1])


def raw_sockets_allowed() -> bool:
    try:
        socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.ntohs(0x0003)).close()
    except (PermissionError, OSError, AttributeError):
        return False
    return True


def external_interfaces() -> list[str]:
    up = []
    for iface in Path("/sys/class/net").iterdir():
        state = (iface / "operstate").read_text().strip() if (iface / "operstate").exists() else ""
        if iface.name != "lo" and state == "up":
            up.append(iface.name)
    return up


@pytest.mark.dds
@pytest.mark.skipif(not raw_sockets_allowed(), reason="capturing packets needs CAP_NET_RAW")
def test_a_harness_participant_listens_on_loopback_only_and_sends_nothing_off_the_host(ros_domain):
    # Control first: with the network settings the same exchange listens beyond loopback (and where this host has
    # an interface up, discovery goes out on it) — what the checks below would see if the defaults leaked.
    network = isolated_env(ros_domain)
    network["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET"
    network["FASTRTPS_DEFAULT_PROFILES_FILE"] = network["FASTDDS_DEFAULT_PROFILES_FILE"] = str(
        DDS_DIR / "fastdds_network.xml")
    ports = rtps_ports(ros_domain)
    heard: dict[str, set] = {}

    def check(key: str):
        def read(pid: int) -> set:
            heard[key] = listening_addresses(pid, ports)
            return heard[key]
        return read

    with RtpsSniffer(ports) as sniffer:
        assert exchange(network, 6.0, check("network")) > 0
    assert any(ip != "127.0.0.1" for ip, _port in heard["network"]), heard["network"]
    if external_interfaces():
        assert sum(n for iface, n in sniffer.counts.items() if iface != "lo") > 0, sniffer.counts

    with RtpsSniffer(ports) as sniffer:
        assert exchange(isolated_env(ros_domain), 6.0, check("local")) > 0
    assert heard["local"] and {ip for ip, _port in heard["local"]} == {"127.0.0.1"}, heard["local"]
    assert sniffer.counts["lo"] > 0, "the sniffer saw no discovery on loopback either: it is not capturing"
    assert {iface for iface in sniffer.counts if iface != "lo"} == set(), sniffer.counts
