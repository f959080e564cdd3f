"""Lighter visual meshes for the camera: URDFs whose visual meshes are decimated to a triangle budget.

The robots' visual meshes carry ~150-185 k triangles (the LEAP Hand's parts alone up to 14 k each), far more than a
640x480 view resolves, and pybullet's OpenGL path on llvmpipe spends most of a frame transforming them.  The camera's
mirror world (:mod:`sim_bridge.core.render_worker`) therefore loads each URDF through :func:`render_urdf`: a copy
whose ``<visual>`` meshes over ``budget`` triangles are replaced by quadric-error decimations (Open3D's
``simplify_quadric_decimation``) of at most ``budget`` triangles.  Everything else stays as it is: links, joints,
origins, scales, materials, and the ``<collision>`` elements (mesh paths only made absolute, as the copy lives
elsewhere), so body ids, link indices, bounding boxes and all physics match the full model.  Meshes with texture
coordinates or a material library are kept whole (decimation would lose their texture mapping).

Decimated meshes are cached under ``<cache>/render_meshes`` (:func:`sim_bridge.core.meshes.cache_dir`), named by the
source file's SHA-1 and the budget, and written atomically; the rewritten URDFs by their content
(:func:`sim_bridge.core.meshes.cached_file`).  A budget of 0 means the full meshes.
"""

from __future__ import annotations

import hashlib
import os
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from sim_bridge.core.meshes import cache_dir, cached_file

DEFAULT_BUDGET = 2000  # triangles per visual mesh; sim_node's render_mesh_budget
_DECIMATABLE = (".obj", ".stl")


def triangle_count(path: str | os.PathLike) -> int:
    """Triangles of a mesh file (as trimesh reads it)."""
    return len(_load(Path(path)).faces)


def decimated(path: str | os.PathLike, budget: int, directory: Path | None = None) -> Path:
    """``path`` itself when it has at most ``budget`` triangles (or textures), else its decimation to ``budget``."""
    path = Path(path)
    if budget <= 0 or path.suffix.lower() not in _DECIMATABLE or _textured(path):
        return path
    data = path.read_bytes()
    folder = (Path(directory) if directory is not None else cache_dir()) / "render_meshes"
    target = folder / f"{path.stem}_{hashlib.sha1(data).hexdigest()[:16]}_t{int(budget)}.obj"
    if target.exists():
        return target
    mesh = _load(path)
    if len(mesh.faces) <= budget:
        return path
    text = _decimate_to_obj(mesh, int(budget), normals=path.suffix.lower() == ".obj" and b"\nvn " in data)
    folder.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    tmp.write_text(text)
    os.replace(tmp, target)  # atomic: a concurrent reader sees all of the file or none
    return target


def render_urdf(urdf: str | os.PathLike, budget: int, directory: Path | None = None) -> Path:
    """A URDF file like ``urdf`` with its visual meshes decimated to ``budget`` triangles; ``urdf`` itself for 0."""
    urdf = Path(urdf)
    if budget <= 0 or not urdf.is_file():
        return urdf  # not a file path here (e.g. a name on pybullet's search path): loaded as it is
    root = ET.fromstring(urdf.read_text())
    changed = False
    for element in ("visual", "collision"):
        for node in root.iter(element):
            for mesh in node.iter("mesh"):
                name = mesh.get("filename", "")
                if not name or "://" in name:
                    continue  # package:// and the like: pybullet resolves them, not a file path here
                source = Path(name) if os.path.isabs(name) else (urdf.parent / name).resolve()
                new = decimated(source, budget, directory) if element == "visual" else source
                if str(new) != name:
                    mesh.set("filename", str(new))
                    changed = True
    if not changed:
        return urdf
    return cached_file(ET.tostring(root, encoding="unicode"), f"{urdf.stem}_render", ".urdf", directory)


def _load(path: Path):
    import trimesh

    return trimesh.load(str(path), force="mesh", process=True)


def _textured(path: Path) -> bool:
    if path.suffix.lower() != ".obj":
        return False
    with open(path, "rb") as f:
        for line in f:
            if line.startswith((b"vt ", b"mtllib ", b"usemtl ")):
                return True
    return False


def _decimate_to_obj(mesh, budget: int, normals: bool) -> str:
    import open3d as o3d
    import trimesh

    source = o3d.geometry.TriangleMesh(
        o3d.utility.Vector3dVector(np.asarray(mesh.vertices, dtype=np.float64)),
        o3d.utility.Vector3iVector(np.asarray(mesh.faces, dtype=np.int32)),
    )
    simple = source.simplify_quadric_decimation(target_number_of_triangles=budget)
    simple.remove_degenerate_triangles()
    simple.remove_unreferenced_vertices()
    out = trimesh.Trimesh(np.asarray(simple.vertices), np.asarray(simple.triangles), process=False)
    return trimesh.exchange.obj.export_obj(out, include_normals=normals, include_color=False, include_texture=False)
