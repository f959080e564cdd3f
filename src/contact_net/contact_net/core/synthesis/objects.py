"""Procedural rigid objects for data synthesis: recipes, meshes, collision parts, reserved evaluation objects.

A *recipe* is a small JSON-able dict ``{"family": str, "params": {...}, "seed": int}``; together with a *scale*
(the longest bounding-box edge in metres) it fully determines a mesh (:func:`build_mesh`). The seed
(paper, section II.A) normalises every model into a unit box, scales it to 4 sizes between 0.05 and 0.4 m,
makes it a watertight manifold, rejects low-volume results and moves the origin to the centre of mass; so
does :func:`build_mesh`. Shapes are built with manifold3d (constructive solid geometry on manifolds), so every
family gives a watertight, consistently wound mesh by construction; :func:`repair_mesh` covers meshes from
elsewhere.

Object frame: origin at the centre of mass (uniform density), axes those of the recipe's construction
(z up for the revolved shapes), metres.

Evaluation objects are reserved: pybullet_data's ``random_urdfs`` and its named objects must never enter
training data. :func:`assert_not_reserved` refuses them (the generator calls it on every task) and
:func:`evaluation_objects` lists the ``random_urdfs`` meshes for the evaluation.
"""

from __future__ import annotations

import functools
import hashlib
import json
import os
from collections.abc import Callable
from dataclasses import dataclass
from io import BytesIO
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np

from contact_geometry import io as geometry_io

CACHE_ENV = "CONTACT_NET_CACHE"
SCALE_RANGE_M = (0.05, 0.4)  # longest bounding-box edge, metres
N_SCALES = 4  # sizes per object (paper, section II.A)
MIN_VOLUME_FRACTION = 0.004  # reject meshes whose volume is below this fraction of scale**3
RESERVED_FAMILY = "pybullet_data"
SEGMENTS = 48  # circular segments of round primitives


class ObjectRejected(ValueError):
    """A recipe gave no usable mesh (not watertight after repair, several bodies, too little volume)."""


class ReservedObjectError(ValueError):
    """An evaluation object (pybullet_data) was about to enter training data."""


# ---------------------------------------------------------------------------------------------- recipes

Recipe = dict[str, Any]


def recipe_key(recipe: Recipe, scale: float | None = None) -> str:
    """A stable 16-hex-digit hash of a recipe (and scale): the key of every on-disk cache."""
    text = json.dumps(recipe, sort_keys=True, separators=(",", ":"))
    if scale is not None:
        text += f"@{float(scale):.9g}"
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _r(x: float) -> float:
    """Parameters are rounded so that recipes stay short in JSON (they are the source of truth)."""
    return float(round(float(x), 4))


def sample_recipe(rng: np.random.Generator, family: str | None = None) -> Recipe:
    """One recipe of ``family`` (uniform over :data:`FAMILIES` when None)."""
    family = str(rng.choice(FAMILIES)) if family is None else family
    if family not in _FAMILIES:
        raise KeyError(f"unknown object family {family!r}; families: {', '.join(FAMILIES)}")
    sampler, _ = _FAMILIES[family]
    return {"family": family, "params": sampler(rng), "seed": int(rng.integers(0, 2**31 - 1))}


def sample_recipes(rng: np.random.Generator, n: int) -> list[Recipe]:
    """``n`` recipes drawn from all families: a shuffled round-robin, so every family appears once per
    :data:`FAMILIES`-sized block."""
    out: list[Recipe] = []
    while len(out) < n:
        for family in rng.permutation(len(FAMILIES)):
            if len(out) == n:
                break
            out.append(sample_recipe(rng, FAMILIES[int(family)]))
    return out


def sample_scales(rng: np.random.Generator, n: int = N_SCALES) -> list[float]:
    """``n`` sizes (m) between 0.05 and 0.4: one log-uniform draw in each of ``n`` equal log-spaced bins."""
    lo, hi = np.log(SCALE_RANGE_M[0]), np.log(SCALE_RANGE_M[1])
    edges = np.linspace(lo, hi, n + 1)
    return [_r(np.exp(rng.uniform(a, b))) for a, b in pairwise(edges)]


# ------------------------------------------------------------------------------------------- families
# Each family: a sampler (rng -> params, arbitrary units) and a builder (params, rng -> manifold3d.Manifold).
# The builder's rng comes from the recipe's seed and is used only for shapes that are random by nature
# (blobs), so a recipe rebuilds identically.


def _m3():
    import manifold3d

    return manifold3d


def _cyl(height: float, r_low: float, r_high: float | None = None, center: bool = True):
    m3 = _m3()
    return m3.Manifold.cylinder(height, r_low, r_low if r_high is None else r_high, SEGMENTS, center)


def _box(x: float, y: float, z: float):
    return _m3().Manifold.cube([x, y, z], True)


def _sphere(r: float):
    return _m3().Manifold.sphere(r, SEGMENTS)


def _revolve(profile: list[tuple[float, float]]):
    """A solid of revolution about z from a closed (radius, height) polygon with radius >= 0."""
    m3 = _m3()
    return m3.Manifold.revolve(m3.CrossSection([profile]), SEGMENTS)


def _bar_handle(length: float, radius: float, standoff: float):
    """A U-shaped bar handle along x: a grip at height ``standoff`` on two posts standing on z = 0."""
    grip = _cyl(length, radius).rotate([0.0, 90.0, 0.0]).translate([0.0, 0.0, standoff])
    post = _cyl(standoff + radius, radius * 0.9, center=False)
    half = length / 2 - radius
    return grip + post.translate([-half, 0.0, 0.0]) + post.translate([half, 0.0, 0.0])


def _p_box(rng):
    return {"x": 1.0, "y": _r(rng.uniform(0.15, 1.0)), "z": _r(rng.uniform(0.15, 1.0))}


def _b_box(p, rng):
    return _box(p["x"], p["y"], p["z"])


def _p_cylinder(rng):
    return {"radius": _r(rng.uniform(0.1, 0.6)), "height": 1.0}


def _b_cylinder(p, rng):
    return _cyl(p["height"], p["radius"])


def _p_sphere(rng):
    return {"radii": [1.0, _r(rng.uniform(0.5, 1.0)), _r(rng.uniform(0.5, 1.0))]}


def _b_sphere(p, rng):
    return _sphere(1.0).scale(p["radii"])


def _p_capsule(rng):
    return {"radius": _r(rng.uniform(0.08, 0.3)), "length": 1.0}


def _b_capsule(p, rng):
    s = _sphere(p["radius"])
    half = p["length"] / 2
    return _m3().Manifold.batch_hull([s.translate([0, 0, -half]), s.translate([0, 0, half])])


def _p_cone(rng):
    return {"radius_bottom": _r(rng.uniform(0.25, 0.6)), "top_fraction": _r(rng.uniform(0.0, 0.5)), "height": 1.0}


def _b_cone(p, rng):
    return _cyl(p["height"], p["radius_bottom"], p["radius_bottom"] * p["top_fraction"])


def _p_torus(rng):
    return {"major": 1.0, "minor": _r(rng.uniform(0.15, 0.45))}


def _b_torus(p, rng):
    m3 = _m3()
    return m3.Manifold.revolve(m3.CrossSection.circle(p["minor"], SEGMENTS).translate([p["major"], 0.0]),
                               SEGMENTS)


def _p_mug(rng):
    return {"radius": _r(rng.uniform(0.3, 0.45)), "height": 1.0, "wall": _r(rng.uniform(0.04, 0.08)),
            "bottom": _r(rng.uniform(0.05, 0.1)), "handle_radius": _r(rng.uniform(0.18, 0.3)),
            "handle_thickness": _r(rng.uniform(0.04, 0.07))}


def _b_mug(p, rng):
    m3 = _m3()
    r, h, wall = p["radius"], p["height"], p["wall"]
    outer = _cyl(h, r, center=False)
    inner = _cyl(h, r - wall, center=False).translate([0, 0, p["bottom"]])
    ring = m3.Manifold.revolve(m3.CrossSection.circle(p["handle_thickness"], SEGMENTS)
                               .translate([p["handle_radius"], 0.0]), SEGMENTS)
    # The ring stands in the x-z plane, centred on the side wall at mid-height; its inner half is cut away.
    ring = ring.rotate([90.0, 0.0, 0.0]).translate([r, 0.0, h / 2]) - _cyl(h, r - wall / 2, center=False)
    return outer - inner + ring


def _p_bowl(rng):
    return {"radius": 1.0, "wall": _r(rng.uniform(0.05, 0.12)), "rim_height": _r(rng.uniform(-0.3, 0.2)),
            "foot": _r(rng.uniform(0.1, 0.3))}


def _b_bowl(p, rng):
    r = p["radius"]
    shell = _sphere(r) - _sphere(r - p["wall"])
    top = p["rim_height"]
    bottom = -r + p["foot"]
    keep = _box(2.2 * r, 2.2 * r, top - bottom).translate([0, 0, (top + bottom) / 2])
    base = _cyl(p["wall"], np.sqrt(max(r * r - bottom * bottom, 1e-6)) * 0.98, center=False).translate([0, 0, bottom])
    return (shell ^ keep) + base


def _p_plate(rng):
    return {"radius": 1.0, "thickness": _r(rng.uniform(0.05, 0.12)), "rim_fraction": _r(rng.uniform(0.6, 0.85)),
            "recess": _r(rng.uniform(0.3, 0.6))}


def _b_plate(p, rng):
    t = p["thickness"]
    plate = _cyl(t, p["radius"], center=False)
    recess = _cyl(t, p["radius"] * p["rim_fraction"], center=False).translate([0, 0, t * (1 - p["recess"])])
    return plate - recess


def _p_bottle(rng):
    return {"body_radius": _r(rng.uniform(0.15, 0.3)), "body_height": _r(rng.uniform(0.45, 0.65)),
            "shoulder": _r(rng.uniform(0.08, 0.2)), "neck_radius_fraction": _r(rng.uniform(0.25, 0.5)),
            "neck_height": _r(rng.uniform(0.1, 0.25))}


def _b_bottle(p, rng):
    rb, hb = p["body_radius"], p["body_height"]
    rn = rb * p["neck_radius_fraction"]
    hs = hb + p["shoulder"]
    return _revolve([(0.0, 0.0), (rb, 0.0), (rb, hb), (rn, hs), (rn, hs + p["neck_height"]),
                     (0.0, hs + p["neck_height"])])


def _p_l_shape(rng):
    return {"long": 1.0, "short": _r(rng.uniform(0.3, 0.8)), "thickness": _r(rng.uniform(0.1, 0.25)),
            "width": _r(rng.uniform(0.1, 0.4))}


def _b_l_shape(p, rng):
    t, w = p["thickness"], p["width"]
    arm = _box(p["long"], t, w).translate([p["long"] / 2, t / 2, 0])
    leg = _box(t, p["short"], w).translate([t / 2, p["short"] / 2, 0])
    return arm + leg


def _p_t_shape(rng):
    return {"bar": 1.0, "stem": _r(rng.uniform(0.4, 0.9)), "thickness": _r(rng.uniform(0.1, 0.25)),
            "width": _r(rng.uniform(0.1, 0.4))}


def _b_t_shape(p, rng):
    t, w = p["thickness"], p["width"]
    bar = _box(p["bar"], t, w).translate([0, p["stem"] + t / 2, 0])
    stem = _box(t, p["stem"] + t / 2, w).translate([0, (p["stem"] + t / 2) / 2, 0])
    return bar + stem


def _p_handle(rng):
    return {"length": 1.0, "radius": _r(rng.uniform(0.04, 0.08)), "standoff": _r(rng.uniform(0.15, 0.35)),
            "base": bool(rng.random() < 0.5)}


def _b_handle(p, rng):
    handle = _bar_handle(p["length"], p["radius"], p["standoff"])
    if p["base"]:
        handle = handle + _box(p["length"] * 1.1, p["radius"] * 5, p["radius"]).translate([0, 0, -p["radius"] / 2])
    return handle


def _p_convex_blob(rng):
    return {"n_points": int(rng.integers(12, 48)), "axes": [1.0, _r(rng.uniform(0.4, 1.0)), _r(rng.uniform(0.4, 1.0))],
            "noise": _r(rng.uniform(0.0, 0.3))}


def _b_convex_blob(p, rng):
    d = rng.normal(size=(p["n_points"], 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    pts = d * np.asarray(p["axes"]) * (1.0 + p["noise"] * rng.uniform(-1.0, 1.0, size=(p["n_points"], 1)))
    return _m3().Manifold.hull_points(pts)


def _p_concave_blob(rng):
    return {"n_lobes": int(rng.integers(3, 7)), "dents": int(rng.integers(0, 3))}


def _b_concave_blob(p, rng):
    centres, radii = [np.zeros(3)], [1.0]
    blob = _sphere(1.0).scale(rng.uniform(0.6, 1.0, size=3).tolist())
    for _ in range(p["n_lobes"] - 1):
        r = rng.uniform(0.4, 0.9)
        i = int(rng.integers(len(centres)))
        d = rng.normal(size=3)
        # Lobes overlap their parent (centre distance < 0.8 of the radii's sum): the blob stays one body.
        c = centres[i] + d / np.linalg.norm(d) * (radii[i] + r) * rng.uniform(0.45, 0.8)
        blob = blob + _sphere(r).scale(rng.uniform(0.6, 1.0, size=3).tolist()).translate(c.tolist())
        centres.append(c)
        radii.append(r)
    lo, hi = np.min(centres, axis=0) - 1.0, np.max(centres, axis=0) + 1.0
    for _ in range(p["dents"]):
        d = rng.normal(size=3)
        c = (lo + hi) / 2 + d / np.linalg.norm(d) * np.linalg.norm(hi - lo) * 0.45
        carved = blob - _sphere(rng.uniform(0.5, 0.9)).translate(c.tolist())
        if not carved.is_empty() and len(carved.decompose()) == 1:
            blob = carved
    return blob


def _p_door_panel(rng):
    return {"height": 1.0, "width": _r(rng.uniform(0.4, 0.8)), "thickness": _r(rng.uniform(0.03, 0.06)),
            "handle_length": _r(rng.uniform(0.12, 0.3)), "handle_radius": _r(rng.uniform(0.012, 0.025)),
            "handle_standoff": _r(rng.uniform(0.04, 0.08))}


def _b_door_panel(p, rng):
    w, h, t = p["width"], p["height"], p["thickness"]
    panel = _box(w, t, h)
    # Grip vertical (handle x -> z), posts out of the front face (handle z -> -y), near the free edge.
    to_front = np.array([[0.0, -1.0, 0.0, w / 2 - 0.12 * w], [0.0, 0.0, -1.0, -t / 2], [1.0, 0.0, 0.0, 0.0]])
    handle = _bar_handle(p["handle_length"], p["handle_radius"], p["handle_standoff"]).transform(to_front)
    return panel + handle


def _p_knob(rng):
    return {"base_radius": _r(rng.uniform(0.3, 0.5)), "base_height": _r(rng.uniform(0.08, 0.2)),
            "stem_radius": _r(rng.uniform(0.12, 0.25)), "stem_height": _r(rng.uniform(0.2, 0.5)),
            "grip": str(rng.choice(["sphere", "disc"])), "grip_radius": _r(rng.uniform(0.3, 0.5))}


def _b_knob(p, rng):
    base = _cyl(p["base_height"], p["base_radius"], center=False)
    top = p["base_height"] + p["stem_height"]
    stem = _cyl(p["stem_height"] + 0.01, p["stem_radius"], center=False).translate([0, 0, p["base_height"] - 0.005])
    if p["grip"] == "sphere":
        grip = _sphere(p["grip_radius"]).translate([0, 0, top + p["grip_radius"] * 0.7])
    else:
        grip = _cyl(p["grip_radius"] * 0.6, p["grip_radius"], center=False).translate([0, 0, top - 0.005])
    return base + stem + grip


def _p_drawer_front(rng):
    return {"width": 1.0, "height": _r(rng.uniform(0.25, 0.6)), "thickness": _r(rng.uniform(0.04, 0.08)),
            "handle": str(rng.choice(["bar", "knob"])), "handle_length": _r(rng.uniform(0.2, 0.5)),
            "handle_radius": _r(rng.uniform(0.015, 0.03)), "handle_standoff": _r(rng.uniform(0.04, 0.08))}


def _b_drawer_front(p, rng):
    w, h, t = p["width"], p["height"], p["thickness"]
    panel = _box(w, t, h)
    if p["handle"] == "bar":
        handle = _bar_handle(p["handle_length"], p["handle_radius"], p["handle_standoff"]).rotate([90.0, 0.0, 0.0])
    else:
        r = p["handle_radius"]
        handle = (_cyl(p["handle_standoff"], r, center=False) +
                  _sphere(2.5 * r).translate([0, 0, p["handle_standoff"] + r])).rotate([90.0, 0.0, 0.0])
    return panel + handle.translate([0.0, -t / 2, 0.0])


_FAMILIES: dict[str, tuple[Callable[[np.random.Generator], dict], Callable[[dict, np.random.Generator], Any]]] = {
    "box": (_p_box, _b_box),
    "cylinder": (_p_cylinder, _b_cylinder),
    "sphere": (_p_sphere, _b_sphere),
    "capsule": (_p_capsule, _b_capsule),
    "cone": (_p_cone, _b_cone),
    "torus": (_p_torus, _b_torus),
    "mug": (_p_mug, _b_mug),
    "bowl": (_p_bowl, _b_bowl),
    "plate": (_p_plate, _b_plate),
    "bottle": (_p_bottle, _b_bottle),
    "l_shape": (_p_l_shape, _b_l_shape),
    "t_shape": (_p_t_shape, _b_t_shape),
    "handle": (_p_handle, _b_handle),
    "convex_blob": (_p_convex_blob, _b_convex_blob),
    "concave_blob": (_p_concave_blob, _b_concave_blob),
    "door_panel": (_p_door_panel, _b_door_panel),
    "knob": (_p_knob, _b_knob),
    "drawer_front": (_p_drawer_front, _b_drawer_front),
}
FAMILIES: tuple[str, ...] = tuple(_FAMILIES)


# ----------------------------------------------------------------------------------------------- meshes


def repair_mesh(mesh):
    """A watertight, consistently and outward wound copy of ``mesh``, or :class:`ObjectRejected`.

    Merges duplicate vertices, drops degenerate and duplicate faces, fixes winding and fills small holes; a
    mesh that is still not a closed manifold is passed through manifold3d, which accepts only manifolds.
    """
    import trimesh

    mesh = trimesh.Trimesh(vertices=np.asarray(mesh.vertices, dtype=np.float64),
                           faces=np.asarray(mesh.faces, dtype=np.int64), process=True, validate=True)
    if not mesh.is_watertight:
        trimesh.repair.fill_holes(mesh)
    if not (mesh.is_watertight and mesh.is_winding_consistent):
        m3 = _m3()
        try:
            solid = m3.Manifold(m3.Mesh(vert_properties=mesh.vertices.astype(np.float32),
                                        tri_verts=mesh.faces.astype(np.uint32)))
        except Exception as exc:  # manifold3d refuses non-manifold input
            raise ObjectRejected(f"mesh is not a closed manifold and could not be repaired: {exc}") from exc
        if solid.status() != m3.Error.NoError or solid.is_empty():
            raise ObjectRejected(f"mesh is not a closed manifold and could not be repaired ({solid.status()})")
        mesh = _manifold_to_trimesh(solid)
    trimesh.repair.fix_normals(mesh)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _manifold_to_trimesh(solid):
    import trimesh

    out = solid.to_mesh()
    return trimesh.Trimesh(vertices=np.asarray(out.vert_properties[:, :3], dtype=np.float64),
                           faces=np.asarray(out.tri_verts, dtype=np.int64), process=True)


def build_mesh(recipe: Recipe, scale: float):
    """The object of ``recipe`` at ``scale`` (m, longest bounding-box edge): a watertight ``trimesh.Trimesh``
    in the object frame (origin at the centre of mass). Raises :class:`ObjectRejected` for unusable shapes and
    :class:`ReservedObjectError` for evaluation objects. Deterministic; memoised (a fresh copy is returned)."""
    assert_not_reserved(recipe)
    if not SCALE_RANGE_M[0] * 0.999 <= float(scale) <= SCALE_RANGE_M[1] * 1.001:
        raise ValueError(f"scale {scale} m outside {SCALE_RANGE_M}")
    return _build_mesh_cached(json.dumps(recipe, sort_keys=True), float(scale)).copy()


@functools.lru_cache(maxsize=64)
def _build_mesh_cached(recipe_json: str, scale: float):
    recipe = json.loads(recipe_json)
    family = recipe.get("family")
    if family not in _FAMILIES:
        raise KeyError(f"unknown object family {family!r}; families: {', '.join(FAMILIES)}")
    rng = np.random.default_rng(int(recipe.get("seed", 0)))
    solid = _FAMILIES[family][1](recipe["params"], rng)
    if solid.is_empty() or solid.status() != _m3().Error.NoError:
        raise ObjectRejected(f"{family}: construction gave no solid ({solid.status()})")
    mesh = repair_mesh(_manifold_to_trimesh(solid))
    return normalise_mesh(mesh, scale, name=family)


def normalise_mesh(mesh, scale: float, name: str = "mesh"):
    """``mesh`` fitted into a unit box (longest bounding-box edge 1, box centred), scaled to ``scale`` m, its
    origin moved to its centre of mass. Rejects several bodies and volume below ``MIN_VOLUME_FRACTION``."""
    mesh = mesh.copy()
    if mesh.body_count != 1:
        raise ObjectRejected(f"{name}: {mesh.body_count} separate bodies")
    lo, hi = mesh.bounds
    mesh.apply_translation(-(lo + hi) / 2)
    mesh.apply_scale(float(scale) / float(np.max(hi - lo)))
    if not mesh.is_watertight or mesh.volume <= 0:
        raise ObjectRejected(f"{name}: not a closed, outward-wound surface after normalisation")
    if mesh.volume < MIN_VOLUME_FRACTION * float(scale) ** 3:
        raise ObjectRejected(f"{name}: volume {mesh.volume:.3g} m^3 below {MIN_VOLUME_FRACTION} x scale^3 "
                             f"({MIN_VOLUME_FRACTION * float(scale) ** 3:.3g} m^3)")
    mesh.apply_translation(-mesh.center_mass)
    return mesh


# -------------------------------------------------------------------------------------- collision parts


def cache_dir() -> Path:
    """contact_net's cache: ``$CONTACT_NET_CACHE``, else ``$XDG_CACHE_HOME/contact_net``, else
    ``~/.cache/contact_net``."""
    return geometry_io.cache_dir("contact_net", env=CACHE_ENV)


def collision_parts(mesh, key: str | None = None, threshold: float = 0.05, max_hulls: int = 32,
                    folder: str | os.PathLike | None = None) -> list:
    """Convex collision parts of ``mesh`` by CoACD (list of ``trimesh.Trimesh``, same frame as ``mesh``).

    Cached on disk under ``cache_dir()/collision/<key>.npz``; ``key`` defaults to a hash of the mesh data
    (pass :func:`recipe_key` of the recipe and scale to skip hashing). ``threshold`` is CoACD's concavity
    threshold (smaller: more, tighter parts).
    """
    import trimesh

    if key is None:
        key = hashlib.sha256(np.ascontiguousarray(mesh.vertices).tobytes() +
                             np.ascontiguousarray(mesh.faces).tobytes()).hexdigest()[:16]
    path = Path(folder) if folder is not None else cache_dir() / "collision"
    path = path / f"{key}-t{threshold:g}-h{max_hulls}.npz"
    if path.is_file():
        data = np.load(path)
        return [trimesh.Trimesh(data[f"v{i}"], data[f"f{i}"], process=False) for i in range(int(data["count"]))]
    import coacd

    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)), threshold=threshold,
                            max_convex_hull=max_hulls, seed=0)
    meshes = [trimesh.Trimesh(np.asarray(v), np.asarray(f), process=True) for v, f in parts]
    arrays: dict[str, np.ndarray] = {"count": np.array(len(meshes))}
    for i, m in enumerate(meshes):
        arrays[f"v{i}"], arrays[f"f{i}"] = np.asarray(m.vertices), np.asarray(m.faces)
    buf = BytesIO()
    np.savez(buf, **arrays)
    geometry_io.atomic_write(path, buf.getvalue())
    return meshes


def object_collision_parts(recipe: Recipe, scale: float, threshold: float = 0.05, max_hulls: int = 32) -> list:
    """CoACD parts of the object of ``recipe`` at ``scale``, cached on disk under ``recipe_key(recipe, scale)``."""
    return collision_parts(build_mesh(recipe, scale), key=recipe_key(recipe, scale), threshold=threshold,
                           max_hulls=max_hulls)


# ------------------------------------------------------------------------------- reserved evaluation set


def _pybullet_data_dir() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath()).resolve()


def assert_not_reserved(obj: Recipe | str | os.PathLike) -> None:
    """Refuse an evaluation object: any path under ``pybullet_data.getDataPath()`` (``random_urdfs`` and the
    named objects) and any recipe of family ``"pybullet_data"`` or whose parameters name such a path.

    Raises :class:`ReservedObjectError`; returns None for everything else.
    """
    if isinstance(obj, dict):
        if obj.get("family") == RESERVED_FAMILY:
            raise ReservedObjectError(f"recipe family {RESERVED_FAMILY!r} is reserved for evaluation "
                                      "and must not enter training data")
        for value in _strings(obj.get("params", {})):
            if ("/" in value or os.sep in value) and _is_reserved_path(value):
                raise ReservedObjectError(f"recipe parameter {value!r} is a pybullet_data path, reserved for "
                                          "evaluation")
        return
    if _is_reserved_path(obj):
        raise ReservedObjectError(f"{os.fspath(obj)} is under pybullet_data ({_pybullet_data_dir()}), "
                                  "reserved for evaluation; it must not enter training data")


def _strings(value: Any):
    if isinstance(value, str):
        yield value
    elif isinstance(value, dict):
        for v in value.values():
            yield from _strings(v)
    elif isinstance(value, (list, tuple)):
        for v in value:
            yield from _strings(v)


def _is_reserved_path(path: str | os.PathLike) -> bool:
    resolved = Path(path).expanduser().resolve()
    root = _pybullet_data_dir()
    return resolved == root or root in resolved.parents


@dataclass(frozen=True)
class EvaluationObject:
    """One reserved evaluation object: its URDF, its mesh and the mesh scale the URDF applies."""

    name: str
    urdf: Path
    mesh: Path
    mesh_scale: float


def evaluation_objects() -> list[EvaluationObject]:
    """pybullet_data's ``random_urdfs`` (1000 procedurally made objects), sorted by name."""
    import xml.etree.ElementTree as ET

    out = []
    for folder in sorted((_pybullet_data_dir() / "random_urdfs").iterdir()):
        urdf = folder / f"{folder.name}.urdf"
        if not urdf.is_file():
            continue
        mesh_el = ET.parse(urdf).getroot().find("link/collision/geometry/mesh")
        if mesh_el is None:
            continue
        scale = float(mesh_el.get("scale", "1").split()[0])
        out.append(EvaluationObject(folder.name, urdf, folder / mesh_el.get("filename"), scale))
    return out
