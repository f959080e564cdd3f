"""`make demo` end to end, small: render -> bag -> contact_launch graph -> recorded clouds check."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.slow
@pytest.mark.dds
def test_demo_pipeline_delivers_every_frame(ros_env, tmp_path):
    out = tmp_path / "demo"
    user_report = ROOT / "out/demo/report.png"
    before = user_report.stat().st_mtime_ns if user_report.exists() else None
    result = subprocess.run(
        [sys.executable, str(ROOT / "tools/demo.py"), "--frames", "4", "--width", "320", "--height", "240",
         "--out", str(out)],
        cwd=ROOT, env=ros_env, capture_output=True, text=True, timeout=240,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    figures = json.loads(result.stdout.strip().splitlines()[-1])
    assert figures["clouds_recorded"] == figures["clouds_unique"] == 4
    assert figures["reprojection_error_m_max"] < 1e-3
    assert (out / "report.png").stat().st_size > 10_000
    assert figures["report"] == str(out / "report.png")
    # The user's own `make demo` output is left alone.
    assert (user_report.stat().st_mtime_ns if user_report.exists() else None) == before


def test_demo_refuses_to_empty_a_folder_that_is_not_its_own(tmp_path):
    keep = tmp_path / "notes.txt"
    keep.write_text("mine")
    result = subprocess.run([sys.executable, str(ROOT / "tools/demo.py"), "--out", str(tmp_path)],
                            cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert result.returncode != 0
    assert "not empty and holds no earlier demo output" in result.stderr
    assert keep.read_text() == "mine"
