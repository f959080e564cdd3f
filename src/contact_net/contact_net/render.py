"""``contact_net render``: one prediction drawn to a PNG (object cloud coloured by contact heat, force arrows).

    contact_net render --hand leap_hand --box 0.12 0.08 0.06 --translation 0.03 0 0 --out push.png
    contact_net render --hand allegro_hand --cloud mug.npy --rotation 0 0 0.4 --samples 10 --out mug.png
    contact_net render --hand leap_hand --mesh part.obj --scale 0.001 --translation 0 0 0.02 --out part.png

The object is a ``(N, 6)`` .npy cloud (xyz m + outward normals), a mesh (sampled on its surface) or a box; the
target motion a rigid one (``--translation`` m and ``--rotation`` rotation vector rad about the cloud's
centroid) or ``--motion FILE.npy`` (N, 3) per point. Two views of the best proposal: heat on every point, the
selected contacts ringed, their contact forces as arrows, and the force map's vectors at the hottest points;
the title gives the wrench residual and timings.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

from contact_common.errors import ContactError
from contact_net.core.example import physics_vector
from contact_net.core.network.predictor import ContactPredictor, ContactQuery, hand_cloud_lookup
from contact_net.core.synthesis.synthetic import box_cloud


def render_prediction(points: np.ndarray, prediction, path: str | Path, title: str = "",
                      proposal: int = 0) -> Path:
    """Draw ``prediction.proposals[proposal]`` on ``points (N, 3)`` (metres) to a PNG at ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = prediction.proposals[proposal]
    pts = np.asarray(points, dtype=np.float64)
    size = float(np.ptp(pts, axis=0).max())
    fig = plt.figure(figsize=(12, 5.5))
    hottest = np.argsort(-p.contact)[: max(1, len(pts) // 40)]
    vmax = max(0.2, float(p.contact.max()))  # an unsure network peaks low: keep its peaks visible
    forces = np.asarray(p.contact_forces, dtype=np.float64).reshape(-1, 3)
    f_scale = 0.35 * size / max(float(np.linalg.norm(forces, axis=1).max(initial=0.0)), 1e-12)
    for k, (elev, azim) in enumerate(((25, -60), (25, 120))):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        sc = ax.scatter(*pts.T, c=p.contact, cmap="inferno", vmin=0.0, vmax=vmax, s=3, depthshade=False)
        fm = p.force[hottest]
        ax.quiver(*pts[hottest].T, *fm.T, length=0.12 * size, normalize=False, color="tab:cyan", linewidth=0.6,
                  alpha=0.6)
        if len(p.contact_indices):
            c = p.contact_points
            ax.scatter(*c.T, s=90, facecolors="none", edgecolors="lime", linewidths=2)
            # arrows end at the contact: the finger pushes along the force
            tail = c - forces * f_scale
            ax.quiver(*tail.T, *(forces * f_scale).T, color="lime", linewidth=2.5, arrow_length_ratio=0.25)
        lo, hi = pts.min(0), pts.max(0)
        mid, half = (lo + hi) / 2, (hi - lo).max() / 2 * 1.2
        ax.set_xlim(mid[0] - half, mid[0] + half)
        ax.set_ylim(mid[1] - half, mid[1] + half)
        ax.set_zlim(mid[2] - half, mid[2] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev=elev, azim=azim)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
    fig.colorbar(sc, ax=fig.axes, shrink=0.6, label="contact heat")
    residual = "" if math.isnan(p.wrench_residual) else f"wrench residual {p.wrench_residual:.3f}, "
    info = (f"{residual}{len(p.contact_indices)} contacts, {len(prediction.proposals)} samples, "
            f"{1e3 * prediction.inference_time_s:.0f} ms")
    fig.suptitle(f"{title}\n{info}" if title else info)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def load_object(args) -> tuple[np.ndarray, np.ndarray]:
    """(points, normals) from --cloud, --mesh or --box."""
    if args.cloud:
        cloud = np.load(args.cloud)
        if cloud.ndim != 2 or cloud.shape[1] < 6:
            raise ValueError(f"{args.cloud}: expected an (N, 6) array of xyz + normals, got {cloud.shape}")
        return cloud[:, :3] * args.scale, cloud[:, 3:6]
    rng = np.random.default_rng(args.seed)
    if args.mesh:
        import trimesh

        mesh = trimesh.load(args.mesh, force="mesh")
        mesh.apply_scale(args.scale)
        pts, faces = trimesh.sample.sample_surface(mesh, args.points, seed=args.seed)
        return np.asarray(pts), np.asarray(mesh.face_normals[faces])
    return box_cloud(np.asarray(args.box, dtype=np.float64) / 2, args.points, rng)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="contact_net render", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    src = p.add_mutually_exclusive_group()
    src.add_argument("--cloud", help="(N, 6) .npy: xyz [m] + outward normals")
    src.add_argument("--mesh", help="a mesh file (obj, stl, ply, ...) to sample")
    src.add_argument("--box", type=float, nargs=3, default=[0.12, 0.08, 0.06], metavar=("X", "Y", "Z"),
                     help="box edge lengths [m] (default when no --cloud/--mesh)")
    p.add_argument("--scale", type=float, default=1.0, help="multiply --cloud/--mesh coordinates by this")
    p.add_argument("--points", type=int, default=2048, help="points sampled on --mesh/--box")
    p.add_argument("--hand", default="leap_hand")
    p.add_argument("--hand-cloud-dir", help="extra hand clouds NAME.npy (contact_net hand-cloud --out)")
    p.add_argument("--object-type", default="rigid")
    p.add_argument("--friction", type=float, default=0.5)
    p.add_argument("--translation", type=float, nargs=3, default=[0.03, 0.0, 0.0], metavar=("X", "Y", "Z"))
    p.add_argument("--rotation", type=float, nargs=3, default=[0.0, 0.0, 0.0], metavar=("RX", "RY", "RZ"),
                   help="rotation vector [rad] about the cloud's centroid")
    p.add_argument("--motion", help="(N, 3) .npy per-point displacement [m] (instead of --translation/--rotation)")
    p.add_argument("--checkpoint", help="network checkpoint [the shipped one]")
    p.add_argument("--samples", type=int, default=10)
    p.add_argument("--max-contacts", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=0)
    p.add_argument("--out", default="prediction.png")
    return p


def main(argv: list[str] | None = None) -> int:
    from scipy.spatial.transform import Rotation

    args = build_parser().parse_args(argv)
    try:
        points, normals = load_object(args)
        if args.motion:
            motion = np.load(args.motion)
        else:
            c = points.mean(0)
            rot = Rotation.from_rotvec(args.rotation)
            motion = rot.apply(points - c) + c + np.asarray(args.translation) - points
        predictor = ContactPredictor(args.checkpoint, hand_cloud=hand_cloud_lookup(args.hand_cloud_dir),
                                     num_threads=args.threads)
        query = ContactQuery(points, normals, args.hand, motion=motion, object_type=args.object_type,
                             physics=physics_vector(friction=args.friction))
        prediction = predictor.predict(query, num_samples=args.samples, max_contacts=args.max_contacts,
                                       seed=args.seed)
    except ContactError as exc:
        print(f"contact_net render: {exc}", file=sys.stderr)
        return 2
    except (ValueError, FileNotFoundError) as exc:
        print(f"contact_net render: {exc}", file=sys.stderr)
        return 2
    title = f"{args.object_type} object, {args.hand}, {predictor.cfg.name} network"
    path = render_prediction(points, prediction, args.out, title)
    best = prediction.best
    print(f"{path}: {len(best.contact_indices)} contacts, wrench residual {best.wrench_residual:.3g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
