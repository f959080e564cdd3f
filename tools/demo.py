#!/usr/bin/env python3
"""make demo: the most complete part of the pipeline that exists, on embedded defaults.

1. pybullet renders an RGB-D sequence of a table-top scene (a mug, a duck, a tray, blocks)
   from a camera moving along an arc, in the RealSense topic layout (rgb8 colour, 16UC1
   millimetre depth aligned to colour, camera info), and writes it to a rosbag2 MCAP file.
2. ``contact_launch config/graphs/demo.yaml`` brings up the graph: ``contact_bag play`` →
   ``rgbd_to_cloud_node`` → ``contact_bag record``; each node its own process over DDS.  The
   player starts paused and is resumed (its ``~/resume`` service) once the chain is subscribed.
3. The recorded clouds are read back, compared with the rendered geometry (every point must
   lie on a rendered surface: its distance to the depth the renderer reports), and drawn to
   ``OUT/report.png``.

    python tools/demo.py [--frames 20] [--width 640 --height 480] [--out out/demo]

The graph runs with ``OUT`` as its working directory (demo.yaml's bag paths are relative), so
any output folder works.  ``OUT`` is emptied first only when it is empty already or holds an
earlier demo's output (the marker file ``.demo-output``); any other folder is refused.

Prints a summary, then one JSON line last.  Exit 1 when frames are lost or wrong.
"""

from __future__ import annotations

import argparse
import json
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
TOPICS = {
    "color": "/camera/color/image_raw",
    "depth": "/camera/aligned_depth_to_color/image_raw",
    "info": "/camera/color/camera_info",
}
CLOUD_TOPIC = "/camera/depth/color/points"
FRAME = "camera_color_optical_frame"


def build_scene(client: int) -> None:
    import pybullet as p
    import pybullet_data

    p.setAdditionalSearchPath(pybullet_data.getDataPath(), physicsClientId=client)
    p.loadURDF("plane.urdf", physicsClientId=client)
    p.loadURDF("table/table.urdf", [0.0, 0.0, 0.0], physicsClientId=client)
    top = 0.625
    p.loadURDF("tray/traybox.urdf", [0.25, 0.1, top], globalScaling=0.6, physicsClientId=client)
    p.loadURDF("objects/mug.urdf", [-0.1, 0.05, top + 0.01], p.getQuaternionFromEuler([0, 0, 1.2]),
               physicsClientId=client)
    p.loadURDF("duck_vhacd.urdf", [0.05, -0.2, top + 0.03], p.getQuaternionFromEuler([1.57, 0, 0.5]),
               globalScaling=1.2, physicsClientId=client)
    for i, (x, y) in enumerate([(-0.3, -0.15), (-0.25, 0.2), (0.3, -0.2)]):
        p.loadURDF("cube_small.urdf", [x, y, top + 0.03 + 0.05 * (i == 1)], globalScaling=1.5,
                   physicsClientId=client)
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    for _ in range(240):  # let the objects settle on the table
        p.stepSimulation(physicsClientId=client)


def render_bag(path: Path, frames: int, width: int, height: int, rate_hz: float) -> dict[str, np.ndarray]:
    """Render the sequence into a bag; return the depth frames for the check in step 3."""
    import pybullet as p
    from rclpy.serialization import serialize_message
    from tqdm import tqdm

    from contact_common.bag import BagWriter
    from contact_common.conversions import Intrinsics, array_to_image, intrinsics_to_camera_info, ns_to_stamp
    from sim_bridge.core.camera import PybulletCamera, depth_to_millimetres, look_at

    intr = Intrinsics.from_fov(width, height, np.deg2rad(42.0))
    intr = Intrinsics(width=intr.width, height=intr.height, k=intr.k, d=intr.d,
                      distortion_model=intr.distortion_model, r=intr.r, p=intr.p, frame_id=FRAME)
    camera = PybulletCamera(intr, near=0.1, far=4.0)
    client = p.connect(p.DIRECT)
    depths = {}
    try:
        build_scene(client)
        t0 = 1_700_000_000 * 10**9
        with BagWriter(path) as bag:
            bag.add_topic(TOPICS["color"], "sensor_msgs/msg/Image")
            bag.add_topic(TOPICS["depth"], "sensor_msgs/msg/Image")
            bag.add_topic(TOPICS["info"], "sensor_msgs/msg/CameraInfo")
            for i in tqdm(range(frames), desc="render RGB-D", unit="frame", disable=not sys.stderr.isatty()):
                angle = np.deg2rad(-25 + 50 * i / max(frames - 1, 1))
                eye = [1.0 * np.sin(angle) * -1, -1.0 * np.cos(angle), 1.25]
                frame = camera.render(client, look_at(eye, [0.0, 0.0, 0.65]))
                stamp_ns = t0 + int(i * 1e9 / rate_hz)
                stamp = ns_to_stamp(stamp_ns)
                color = array_to_image(frame.rgb, "rgb8", FRAME, stamp)
                depth = array_to_image(depth_to_millimetres(frame.depth_m), "16UC1", FRAME, stamp)
                info = intrinsics_to_camera_info(intr, stamp)
                for key, msg in (("info", info), ("color", color), ("depth", depth)):
                    bag.write(TOPICS[key], stamp_ns, serialize_message(msg))
                depths[stamp_ns] = depth_to_millimetres(frame.depth_m).astype(np.float32) / 1000.0
    finally:
        p.disconnect(client)
    return depths


MARKER = ".demo-output"


def prepare_out(out: Path) -> None:
    """Make ``out`` an empty folder, refusing to delete anything that is not an earlier demo's output."""
    if out.exists():
        if not out.is_dir():
            raise SystemExit(f"[demo] --out {out}: not a folder")
        if any(out.iterdir()) and not (out / MARKER).exists():
            raise SystemExit(f"[demo] --out {out}: the folder is not empty and holds no earlier demo output "
                             f"({MARKER}); choose an empty or new folder")
        shutil.rmtree(out)
    out.mkdir(parents=True)
    (out / MARKER).write_text("written by tools/demo.py; the folder is emptied by the next run\n")


def run_graph(out: Path, timeout_s: float) -> tuple[int, float]:
    """Bring the graph up in ``out``, start the (paused) player once every consumer is subscribed."""
    import rclpy
    from std_srvs.srv import Trigger

    start = time.monotonic()
    graph = subprocess.Popen(["contact_launch", str(ROOT / "config/graphs/demo.yaml")], cwd=out)
    rclpy.init()
    node = rclpy.create_node("demo_supervisor")
    try:
        resume = node.create_client(Trigger, "/player/resume")
        deadline = time.monotonic() + 30.0
        # The recorder subscribes to the cloud topic once rgbd_to_cloud advertises it; the
        # player waits paused so that no frame is published before the whole chain listens.
        while not (node.count_subscribers(CLOUD_TOPIC) and all(node.count_subscribers(t) for t in TOPICS.values())
                   and resume.service_is_ready()):
            if time.monotonic() > deadline or graph.poll() is not None:
                print("[demo] the graph did not come up within 30 s", file=sys.stderr)
                graph.terminate()
                return graph.wait(), time.monotonic() - start
            rclpy.spin_once(node, timeout_sec=0.05)
        future = resume.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=10.0)
        if not (future.done() and future.result().success):
            print("[demo] the player did not resume", file=sys.stderr)
    finally:
        node.destroy_node()
        rclpy.shutdown()
    try:
        return graph.wait(timeout=timeout_s), time.monotonic() - start
    except subprocess.TimeoutExpired:
        graph.send_signal(signal.SIGINT)
        return graph.wait(timeout=30), time.monotonic() - start


def check_clouds(clouds_path: Path, depths: dict[int, np.ndarray], intr_k: np.ndarray) -> dict:
    """Every recorded point must re-project onto its pixel with the rendered depth."""
    from contact_common.bag import open_bag
    from contact_common.conversions import cloud_to_points, stamp_to_ns

    errors, counts, stamps = [], [], []
    last_points = last_rgb = None
    with open_bag(clouds_path) as bag:
        for message in bag.messages():
            if message.topic != CLOUD_TOPIC:
                continue
            cloud = bag.deserialize(message)
            stamp = stamp_to_ns(cloud.header.stamp)
            pts = cloud_to_points(cloud, ("x", "y", "z", "rgb"))
            xyz = pts[:, :3]
            depth = depths[stamp]
            u = np.rint(intr_k[0, 0] * xyz[:, 0] / xyz[:, 2] + intr_k[0, 2]).astype(int)
            v = np.rint(intr_k[1, 1] * xyz[:, 1] / xyz[:, 2] + intr_k[1, 2]).astype(int)
            errors.append(np.abs(depth[v, u] - xyz[:, 2]))
            counts.append(len(xyz))
            stamps.append(stamp)
            last_points, last_rgb = xyz, pts[:, 3]
    err = np.concatenate(errors) if errors else np.array([np.nan])
    return {
        "clouds": len(counts),
        "stamps": stamps,
        "points_median": int(np.median(counts)) if counts else 0,
        "reprojection_error_m_max": float(np.max(err)),
        "last_points": last_points,
        "last_rgb": last_rgb,
    }


def draw_report(path: Path, rgb_frame: np.ndarray, depth: np.ndarray, points, packed_rgb) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from contact_common.conversions import unpack_rgb

    fig = plt.figure(figsize=(15, 4.8))
    ax = fig.add_subplot(1, 3, 1)
    ax.imshow(rgb_frame)
    ax.set_title("camera/color/image_raw (rgb8)")
    ax.axis("off")
    ax = fig.add_subplot(1, 3, 2)
    im = ax.imshow(np.where(depth > 0, depth, np.nan), cmap="viridis")
    fig.colorbar(im, ax=ax, label="depth [m]")
    ax.set_title("aligned depth (16UC1 mm)")
    ax.axis("off")
    ax = fig.add_subplot(1, 3, 3, projection="3d")
    if points is not None and len(points):
        sel = np.random.default_rng(0).choice(len(points), size=min(len(points), 20000), replace=False)
        colours = unpack_rgb(packed_rgb[sel].astype(np.float32)) / 255.0
        ax.scatter(points[sel, 0], points[sel, 2], -points[sel, 1], c=colours, s=0.5)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("z (forward) [m]")
        ax.set_zlabel("-y (up) [m]")
        shown = points[sel]
        ax.set_box_aspect(tuple(np.ptp(shown[:, [0, 2, 1]], axis=0) + 1e-3))
        ax.view_init(elev=35, azim=-100)
    ax.set_title("camera/depth/color/points (recorded)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=480)
    parser.add_argument("--rate", type=float, default=5.0, help="frame rate of the recorded sequence [Hz]")
    parser.add_argument("--out", type=Path, default=ROOT / "out/demo")
    args = parser.parse_args()
    args.out = args.out.resolve()
    prepare_out(args.out)

    print(f"[demo] 1/3 rendering {args.frames} RGB-D frames ({args.width}x{args.height}) -> {args.out / 'rgbd'}")
    t = time.monotonic()
    depths = render_bag(args.out / "rgbd", args.frames, args.width, args.height, args.rate)
    render_s = time.monotonic() - t

    print("[demo] 2/3 contact_launch config/graphs/demo.yaml (player -> rgbd_to_cloud_node -> recorder)")
    rc, graph_s = run_graph(args.out, timeout_s=120 + args.frames / args.rate)
    if rc != 0:
        print(f"[demo] the graph exited with code {rc}", file=sys.stderr)
        return 1

    print("[demo] 3/3 checking the recorded clouds against the rendered depth")
    from contact_common.bag import open_bag
    from contact_common.conversions import camera_info_to_intrinsics, image_to_array

    with open_bag(args.out / "rgbd") as bag:
        msgs = {m.topic: bag.deserialize(m) for m in bag.messages()}
    intr = camera_info_to_intrinsics(msgs[TOPICS["info"]])
    result = check_clouds(args.out / "clouds", depths, intr.k)
    draw_report(args.out / "report.png", image_to_array(msgs[TOPICS["color"]]),
                image_to_array(msgs[TOPICS["depth"]]).astype(np.float32) / 1000.0,
                result.pop("last_points"), result.pop("last_rgb"))
    stamps = result.pop("stamps")
    figures = {
        "demo": "rgbd_to_cloud",
        "frames_rendered": args.frames,
        "clouds_recorded": result["clouds"],
        "clouds_unique": len(set(stamps)),
        "points_per_cloud_median": result["points_median"],
        "reprojection_error_m_max": result["reprojection_error_m_max"],
        "render_s": round(render_s, 2),
        "graph_s": round(graph_s, 2),
        "report": str(args.out / "report.png"),
    }
    for key, value in figures.items():
        print(f"  {key:<26} {value}")
    print(json.dumps(figures))
    ok = result["clouds"] == args.frames == len(set(stamps)) and result["reprojection_error_m_max"] < 1e-3
    if not ok:
        print("[demo] FAILED: frames lost or clouds do not match the rendered depth", file=sys.stderr)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
