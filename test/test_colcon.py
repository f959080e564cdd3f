"""The native ROS 2 path: `colcon build` of src/ installs executables where `ros2 run` looks.

Without a ROS install this builds against the venv underlay (tools/colcon_build.sh), then
finds each executable the way `ros2 run PKG EXE` does (ament index prefix + lib/PKG/EXE),
in a shell that sourced the workspace's install/setup.bash, and runs it with --help.
"""

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = {"contact_common": ["contact_bag", "contact_launch"], "contact_perception": ["rgbd_to_cloud_node"]}


@pytest.mark.slow
@pytest.mark.timeout(1500)  # the whole budget of its two steps (build 1200 s, run 300 s), not the suite's 300 s
def test_colcon_workspace_build_and_ros2_run_layout(tmp_path):
    build = subprocess.run(
        ["bash", str(ROOT / "tools/colcon_build.sh"), "--build-base", str(tmp_path / "build"),
         "--install-base", str(tmp_path / "install")],
        capture_output=True, text=True, timeout=1200, env=dict(os.environ, CONTACT_COLCON_USE_VENV="1"),
    )
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    install = tmp_path / "install"
    for pkg, exes in EXECUTABLES.items():
        for exe in exes:
            assert (install / pkg / "lib" / pkg / exe).is_file(), f"{pkg}/{exe} not at lib/{pkg}/{exe}"

    # What `ros2 run` does: the package prefix from the ament index, then lib/<pkg>/<exe>.
    script = f"""
set -e
export AMENT_PREFIX_PATH="$VIRTUAL_ENV"
set +u
. "{install}/setup.bash"
python - <<'PY'
import os, subprocess, sys
from ament_index_python.packages import get_package_prefix
for pkg, exes in {EXECUTABLES!r}.items():
    prefix = get_package_prefix(pkg)
    assert prefix.startswith("{install}"), (pkg, prefix)
    for exe in exes:
        path = os.path.join(prefix, "lib", pkg, exe)
        out = subprocess.run([path, "--help"], capture_output=True, text=True, timeout=60)
        assert out.returncode == 0 and "usage" in out.stdout.lower(), (path, out.stderr)
import contact_interfaces.msg
assert contact_interfaces.msg.__file__.startswith("{install}"), contact_interfaces.msg.__file__
print("ros2-run layout ok")
PY
"""
    run = subprocess.run(["bash", "-c", script], capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert "ros2-run layout ok" in run.stdout
