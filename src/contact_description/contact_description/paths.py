"""Where the robot models and the robot configurations are.

The URDFs and meshes are package data of ``contact_description`` (``robots/``: the vendored models with
their provenance and licences in ``robots/SOURCES.md``; ``models/``: the models written for this project),
found through :mod:`importlib.resources`, so the same code works from an editable pip install and from a
colcon install, whatever the working directory.

Robot assemblies are YAML files (``config/robots/<name>.yaml`` of the repository); :func:`config_dirs`
says where a name is looked up.
"""

from __future__ import annotations

import os
from pathlib import Path

PACKAGE = "contact_description"

# Part name -> URDF path inside the package. The parts are what assemblies are built from.
_PARTS = {
    "leap_hand_right": "robots/leap_hand_right/leap_hand_right.urdf",
    "leap_hand_right_nb": "robots/leap_hand_right/leap_hand_right_nb.urdf",
    "allegro_hand_right": "robots/allegro_hand_right/allegro_hand_right.urdf",
    "flexiv_rizon4s": "robots/flexiv_rizon4s/rizon4s.urdf",
    "movo_jaco7_kg3": "robots/movo_jaco7_kg3/movo_right_jaco7_kg3.urdf",
    "movo_body": "models/movo_body/movo_body.urdf",
    "parallel_gripper": "robots/parallel_gripper/parallel_gripper.urdf",
}
CONFIG_PATH_ENV = "CONTACT_ROBOT_CONFIG_PATH"  # extra folders of robot YAMLs, os.pathsep-separated
HAND_CONFIG_PATH_ENV = "CONTACT_HAND_CONFIG_PATH"  # extra folders of hand YAMLs, os.pathsep-separated


def package_dir() -> Path:
    """The installed ``contact_description`` folder (a real directory: the package is not zip-safe)."""
    here = Path(__file__).resolve().parent
    if not (here / "robots").is_dir():
        raise RuntimeError(f"{PACKAGE} is not installed as plain files ({here}); pybullet needs real paths")
    return here


def robots_dir() -> Path:
    """The vendored robot models (URDFs, meshes, licence files, ``SOURCES.md``)."""
    return package_dir() / "robots"


def models_dir() -> Path:
    """Models written for this project (simple-shape bodies where no meshes exist)."""
    return package_dir() / "models"


def available_parts() -> dict[str, Path]:
    """Part name -> URDF path, for the parts whose files are present."""
    parts = {name: package_dir() / rel for name, rel in _PARTS.items()}
    return {name: path for name, path in parts.items() if path.is_file()}


def urdf_path(name: str) -> Path:
    """The URDF of part ``name`` (``leap_hand_right``, ``allegro_hand_right``, ``flexiv_rizon4s``, ...)."""
    parts = available_parts()
    if name not in parts:
        raise KeyError(f"unknown robot part {name!r}; available: {', '.join(sorted(parts))}")
    return parts[name]


def config_dirs() -> list[Path]:
    """Folders searched for ``<name>.yaml``, first match wins.

    ``$CONTACT_ROBOT_CONFIG_PATH`` (os.pathsep-separated), then ``$CONTACT_ROOT/config/robots`` (``env.sh``
    sets ``CONTACT_ROOT``), then ``config/robots`` of the source tree this package lives in (an editable
    install). Never the working directory.
    """
    dirs = [Path(p) for p in os.environ.get(CONFIG_PATH_ENV, "").split(os.pathsep) if p]
    if os.environ.get("CONTACT_ROOT"):
        dirs.append(Path(os.environ["CONTACT_ROOT"]) / "config" / "robots")
    source_tree = Path(__file__).resolve().parents[3]  # src/contact_description/contact_description/
    dirs.append(source_tree / "config" / "robots")
    unique: list[Path] = []
    for d in dirs:
        if d not in unique:
            unique.append(d)
    return unique


def hand_config_dirs() -> list[Path]:
    """Folders searched for hand model YAMLs (``config/hands``), first match wins: ``$CONTACT_HAND_CONFIG_PATH``,
    ``$CONTACT_ROOT/config/hands``, then ``config/hands`` of this package's source tree."""
    dirs = [Path(p) for p in os.environ.get(HAND_CONFIG_PATH_ENV, "").split(os.pathsep) if p]
    if os.environ.get("CONTACT_ROOT"):
        dirs.append(Path(os.environ["CONTACT_ROOT"]) / "config" / "hands")
    dirs.append(Path(__file__).resolve().parents[3] / "config" / "hands")
    unique: list[Path] = []
    for d in dirs:
        if d not in unique:
            unique.append(d)
    return unique


def available_robots() -> dict[str, Path]:
    """Assembly name -> YAML path, over :func:`config_dirs` (earlier folders shadow later ones)."""
    found: dict[str, Path] = {}
    for d in config_dirs():
        if d.is_dir():
            for path in sorted(d.glob("*.yaml")):
                found.setdefault(path.stem, path)
    return found


def config_path(name_or_yaml: str | os.PathLike) -> Path:
    """A robot YAML from an assembly name (``flexiv_leap``) or a path to a ``.yaml`` file."""
    text = os.fspath(name_or_yaml)
    if text.endswith((".yaml", ".yml")) or os.sep in text:
        path = Path(text).expanduser()
        if not path.is_file():
            raise FileNotFoundError(f"robot configuration {path} does not exist")
        return path.resolve()
    robots = available_robots()
    if text not in robots:
        searched = ", ".join(str(d) for d in config_dirs())
        raise KeyError(f"no robot configuration {text!r} (searched {searched}); available: {sorted(robots)}")
    return robots[text]
