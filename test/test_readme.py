"""README.md stays true: its node table is what the nodes declare; its commands exist."""

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_node_table_matches_declared_interfaces():
    result = subprocess.run([sys.executable, str(ROOT / "tools/node_table.py"), "--check"],
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr


def test_readme_names_the_two_commands_and_they_exist():
    readme = (ROOT / "README.md").read_text()
    makefile = (ROOT / "Makefile").read_text()
    for target in ("demo", "test"):
        assert f"make {target}" in readme
        assert re.search(rf"^{target}:", makefile, re.M), target
    ci = (ROOT / ".ci/run").read_text()
    assert "make test" in ci


PACKAGES = sorted(p.parent.name for p in (ROOT / "src").glob("*/package.xml"))


def test_every_package_has_a_readme_linked_from_the_root_readme():
    readme = (ROOT / "README.md").read_text()
    for package in PACKAGES:
        assert (ROOT / "src" / package / "README.md").is_file(), package
        assert f"(src/{package}/README.md)" in readme, f"README.md does not link src/{package}/README.md"


def test_package_readmes_are_true():
    """Each names its package's executables; every module it names exists; every relative link resolves."""
    import importlib.metadata as md
    import importlib.util

    scripts = [ep for ep in md.entry_points(group="console_scripts") if ep.value.split(".")[0] in PACKAGES]
    for package in PACKAGES:
        path = ROOT / "src" / package / "README.md"
        text = path.read_text()
        for ep in scripts:
            if ep.value.split(".")[0] == package:
                assert f"`{ep.name}`" in text, f"{path}: executable {ep.name} is not named"
        for name in set(re.findall(rf"`({package}(?:\.\w+)+)`", text)):
            assert importlib.util.find_spec(name) is not None, f"{path}: no module {name}"
        for target in re.findall(r"\]\(([^)#]+)(?:#[^)]*)?\)", text):
            if "://" not in target:
                assert (path.parent / target).exists(), f"{path}: broken link {target}"
