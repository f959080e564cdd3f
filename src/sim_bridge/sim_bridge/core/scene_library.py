"""The scene library: scene files found by name in the scene folders, read and validated."""

from __future__ import annotations

import os
from pathlib import Path

from contact_geometry.config import load_yaml
from sim_bridge.core.scene_config import SceneConfig, SceneConfigError, parse_scene_config

SCENE_PATH_ENV = "CONTACT_SCENE_PATH"


class SceneNotFoundError(SceneConfigError, KeyError):
    """No scene of that name, or no such file (a KeyError too, for lookups that expect one)."""

    __str__ = ValueError.__str__  # KeyError's would quote the message


def scene_dirs() -> list[Path]:
    """Folders searched for ``<name>.yaml``, first match wins.

    ``$CONTACT_SCENE_PATH`` (os.pathsep-separated), ``$CONTACT_ROOT/config/scenes`` (``env.sh`` sets
    ``CONTACT_ROOT``), then ``config/scenes`` of the source tree this package lives in.
    """
    dirs = [Path(p) for p in os.environ.get(SCENE_PATH_ENV, "").split(os.pathsep) if p]
    if os.environ.get("CONTACT_ROOT"):
        dirs.append(Path(os.environ["CONTACT_ROOT"]) / "config" / "scenes")
    dirs.append(Path(__file__).resolve().parents[4] / "config" / "scenes")  # src/sim_bridge/sim_bridge/core/
    unique: list[Path] = []
    for d in dirs:
        if d not in unique:
            unique.append(d)
    return unique


def available_scenes() -> dict[str, Path]:
    """Scene name → file, over :func:`scene_dirs` (earlier folders shadow later ones)."""
    found: dict[str, Path] = {}
    for d in scene_dirs():
        if d.is_dir():
            for path in sorted(d.glob("*.yaml")):
                found.setdefault(path.stem, path)
    return found


def load_scene_config(name_or_path: str | os.PathLike) -> SceneConfig:
    """Read and validate a scene: a name from :func:`available_scenes` or a path to a YAML file."""
    text = str(name_or_path)
    if text.endswith((".yaml", ".yml")) or os.sep in text:
        path = Path(text)
    else:
        scenes = available_scenes()
        if text not in scenes:
            raise SceneNotFoundError(f"unknown scene {text!r}; available: {', '.join(sorted(scenes)) or 'none'}")
        path = scenes[text]
    data = load_yaml(path, "scene file", error=SceneConfigError, missing=SceneNotFoundError)
    return parse_scene_config(data, path)
