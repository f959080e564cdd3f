"""``contact_net hand-cloud``: the 2048-point cloud (+ outward normals) that describes a hand to the network.

    contact_net hand-cloud leap_hand --out hands/              # a built-in hand → hands/leap_hand.npy
    contact_net hand-cloud my_hand --urdf my_hand.urdf --joint thumb_rot=0.3 --out hands/ --png hands/my_hand.png
    heatmap_node --ros-args -p hand_cloud_dir:=hands/          # the node now knows my_hand

Built-in hands (``contact_description.hands``) use their own open pose and sampler. Any other hand is read from its
URDF: visual meshes (and boxes, cylinders, spheres) placed by forward kinematics (pinocchio) at the given joint
values (default 0, clamped into the limits), sampled area-weighted, thinned by farthest-point sampling to
``--points``. Positions in metres in the URDF's root frame; normals outward. The file is ``(N, 6)`` float32.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

from contact_description.hands import link_visuals
from contact_geometry.sampling import farthest_point_indices
from contact_net.core.hand_clouds import hand_cloud


def _resolve_mesh_paths(urdf_xml: str, base: Path) -> str:
    """Mesh ``filename``s relative to the URDF, ``file://`` or ``package://pkg/...`` (searched for a folder
    named ``pkg`` at or above the URDF's folder) → absolute paths."""

    def resolve(match: re.Match) -> str:
        name = match.group(2)
        if name.startswith("file://"):
            path = Path(name[len("file://"):])
        elif name.startswith("package://"):
            pkg, _, rest = name[len("package://"):].partition("/")
            path = next((d / pkg / rest for d in [base, *base.parents] if (d / pkg / rest).exists()), base / rest)
            if base.name == pkg:
                path = base / rest
        else:
            path = Path(name) if Path(name).is_absolute() else base / name
        return f'{match.group(1)}"{path}"'

    return re.sub(r'(filename=)"([^"]+)"', resolve, urdf_xml)


def urdf_hand_cloud(urdf: str | Path, joints: dict[str, float] | None = None, n_points: int = 2048,
                    seed: int = 0) -> np.ndarray:
    """(n_points, 6) float32 cloud of the hand in ``urdf`` at joint values ``joints`` (by name; others 0)."""
    import pinocchio as pin
    import trimesh

    urdf = Path(urdf)
    xml = _resolve_mesh_paths(urdf.read_text(), urdf.resolve().parent)
    model = pin.buildModelFromXML(xml)
    data = model.createData()
    q = pin.neutral(model)
    for name, value in (joints or {}).items():
        if not model.existJointName(name):
            raise KeyError(f"{urdf.name} has no joint {name!r}")
        jid = model.getJointId(name)
        iq = model.joints[jid].idx_q
        q[iq] = np.clip(value, model.lowerPositionLimit[iq], model.upperPositionLimit[iq])
    pin.framesForwardKinematics(model, data, q)
    meshes = []
    for link, parts in link_visuals(xml).items():
        if not model.existFrame(link):
            continue
        placement = np.asarray(data.oMf[model.getFrameId(link)].homogeneous)
        for mesh in parts:
            meshes.append(mesh.copy().apply_transform(placement))
    if not meshes:
        raise ValueError(f"{urdf} has no visual geometry")
    mesh = trimesh.util.concatenate(meshes)
    pts, faces = trimesh.sample.sample_surface(mesh, 8 * n_points, seed=seed)
    idx = np.sort(farthest_point_indices(pts, n_points, start=0))  # in the cloud's own order
    return np.concatenate([pts[idx], mesh.face_normals[faces][idx]], axis=1).astype(np.float32)


def save_preview(cloud: np.ndarray, path: str | Path, title: str) -> None:
    """Three orthographic views of a hand cloud (normals as short ticks) to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(12, 4))
    pts, nrm = cloud[:, :3], cloud[:, 3:6]
    for ax, (i, j), name in zip(axes, ((0, 1), (0, 2), (1, 2)), ("xy", "xz", "yz")):
        ax.scatter(pts[:, i], pts[:, j], s=1, c=pts[:, 3 - i - j], cmap="viridis")
        ax.quiver(pts[::8, i], pts[::8, j], nrm[::8, i], nrm[::8, j], scale=60, width=0.002, alpha=0.4)
        ax.set_aspect("equal")
        ax.set_title(f"{title}: {name} [m]")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="contact_net hand-cloud", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("name", help="hand name (a built-in hand, or the name to give a --urdf hand)")
    p.add_argument("--urdf", help="sample this URDF instead of a built-in hand")
    p.add_argument("--joint", action="append", default=[], metavar="NAME=RAD",
                   help="joint value of the open pose (--urdf only; repeatable; default 0)")
    p.add_argument("--points", type=int, default=2048)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=".", help="folder (writes NAME.npy) or .npy file [.]")
    p.add_argument("--png", help="also write a preview PNG here")
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.urdf:
            joints = {}
            for item in args.joint:
                name, _, value = item.partition("=")
                joints[name] = float(value)
            cloud = urdf_hand_cloud(args.urdf, joints, args.points, args.seed)
        else:
            if args.joint:
                raise ValueError("--joint needs --urdf (built-in hands have their own open pose)")
            cloud = np.asarray(hand_cloud(args.name, args.points), dtype=np.float32)
    except (KeyError, ValueError, FileNotFoundError) as exc:
        print(f"contact_net hand-cloud: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    path = out if out.suffix == ".npy" else out / f"{args.name}.npy"
    path.parent.mkdir(parents=True, exist_ok=True)
    np.save(path, cloud)
    if args.png:
        save_preview(cloud, args.png, args.name)
    extent = np.ptp(cloud[:, :3], axis=0)
    print(f"{path}: {len(cloud)} points, extent {extent[0]:.3f} x {extent[1]:.3f} x {extent[2]:.3f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
