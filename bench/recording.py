"""Messages lost by ``contact_bag record`` while an RGB-D camera and its cloud stream at 30 Hz.

This process publishes, per frame, what a camera and ``rgbd_to_cloud_node`` publish under the stack's topic names:
``camera/color/image_raw`` (rgb8), ``camera/aligned_depth_to_color/image_raw`` (16UC1, mm),
``camera/color/camera_info`` and ``camera/depth/color/points`` (organised x,y,z,rgb float32, one point per pixel),
``--width`` x ``--height``, at ``--rate`` Hz for ``--seconds``, with the QoS the stack's camera topics offer
(``--qos sensor_data``: best effort, keep last 5) or reliable ones (``--qos reliable``). ``contact_bag record`` runs
as its own process on the session's domain; when the camera stops it is stopped with SIGINT (it drains what DDS
holds and closes the bag), then the bag is read back and every recorded message is identified by its header stamp
(unique per frame): ``lost`` = published - recorded, per topic; ``duplicated`` counts a stamp recorded twice.

    python bench/recording.py --seconds 60                      # the promise's figure (bag of ~2.9 GB at 320x240)
    python bench/recording.py --seconds 10 --width 640 --height 480 --qos reliable

The bag is deleted afterwards (``--keep`` keeps it); a run whose bag would not fit the free disk space (with
2 GiB to spare) is refused. Prints a table, then a JSON last line.
"""

from __future__ import annotations

import argparse
import json
import shutil
import struct
import sys
import time

import numpy as np

from contact_common.testing import BenchSession

TOPICS = {
    "color": "/camera/color/image_raw",
    "depth": "/camera/aligned_depth_to_color/image_raw",
    "info": "/camera/color/camera_info",
    "points": "/camera/depth/color/points",
}
STAMP = struct.Struct("<iI")  # header.stamp (sec, nanosec) right after the 4-byte CDR encapsulation header


def frame_messages(width: int, height: int, seed: int = 0) -> dict:
    """One frame of each topic: a plane 1 m away with noise, its colours and its organised cloud."""
    from contact_common.conversions import (
        Intrinsics,
        array_to_image,
        intrinsics_to_camera_info,
        pack_rgb,
        points_to_cloud,
    )

    rng = np.random.default_rng(seed)
    fx = fy = 0.94 * width
    intr = Intrinsics(width, height, np.array([[fx, 0.0, width / 2], [0.0, fy, height / 2], [0.0, 0.0, 1.0]]),
                      frame_id="camera_color_optical_frame")
    u, v = np.meshgrid(np.arange(width), np.arange(height))
    z = 1.0 + 0.01 * rng.standard_normal((height, width))
    xyz = np.stack([(u - width / 2) / fx * z, (v - height / 2) / fy * z, z], axis=-1).astype(np.float32)
    rgb = rng.integers(0, 256, size=(height, width, 3), dtype=np.uint8)
    frame = "camera_color_optical_frame"
    info = intrinsics_to_camera_info(intr)
    return {
        "color": array_to_image(rgb, "rgb8", frame),
        "depth": array_to_image(np.round(z * 1000).astype(np.uint16), "16UC1", frame),
        "info": info,
        "points": points_to_cloud(xyz, frame, None, rgb=pack_rgb(rgb.reshape(-1, 3)).reshape(height, width)),
    }


def message_bytes(msg) -> int:
    from rclpy.serialization import serialize_message

    return len(serialize_message(msg))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=60.0, help="how long the camera streams [s] (default 60)")
    parser.add_argument("--rate", type=float, default=30.0, help="frame rate [Hz] (default 30)")
    parser.add_argument("--width", type=int, default=320, help="image width [px] (default 320)")
    parser.add_argument("--height", type=int, default=240, help="image height [px] (default 240)")
    parser.add_argument("--qos", choices=("sensor_data", "reliable"), default="sensor_data",
                        help="the publishers' QoS (default sensor_data, as the stack's camera topics)")
    parser.add_argument("--keep", action="store_true", help="keep the bag (its path is printed)")
    args = parser.parse_args()

    from sensor_msgs.msg import CameraInfo, Image, PointCloud2

    from contact_common.bag import open_bag
    from contact_common.qos import profile

    types = {"color": Image, "depth": Image, "info": CameraInfo, "points": PointCloud2}
    msgs = frame_messages(args.width, args.height)
    frames = round(args.rate * args.seconds)
    per_frame = sum(message_bytes(m) for m in msgs.values())
    with BenchSession("recording") as s:
        out = s.log_dir / "bag"
        need = frames * per_frame * 1.02 + 2 * 2**30
        free = shutil.disk_usage(s.log_dir).free
        if need > free:
            print(f"recording: the bag would need {need / 2**30:.1f} GiB with 2 GiB to spare, {free / 2**30:.1f} GiB "
                  f"free in {s.log_dir}: use fewer --seconds or a smaller --width / --height", file=sys.stderr)
            return 2
        recorder = s.launcher("contact_bag", "record", "-o", str(out), *TOPICS.values())
        pubs = {k: s.ros.publisher(types[k], TOPICS[k], profile(args.qos)) for k in TOPICS}
        for topic in TOPICS.values():
            s.ros.wait_for_subscribers(topic, timeout=60.0)
        time.sleep(1.0)  # the recorder logs "recording <topic>" once subscribed; let its last matches settle

        sent: list[int] = []
        late = 0
        period = 1.0 / args.rate
        start = time.monotonic()
        for i in range(frames):
            delay = start + i * period - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            elif delay < -period:
                late += 1
            now = time.time_ns()
            sec, nsec = divmod(now, 1_000_000_000)
            for k, msg in msgs.items():
                msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nsec
                pubs[k].publish(msg)
            sent.append(now)
        span = time.monotonic() - start
        time.sleep(2.0)  # what is in flight reaches the recorder
        code = recorder.stop(timeout=120.0)
        if code != 0:
            print(recorder.output()[-3000:], file=sys.stderr)
            raise RuntimeError(f"contact_bag record exited {code}")

        wanted = set(sent)
        recorded = {k: [] for k in TOPICS}
        by_topic = {t: k for k, t in TOPICS.items()}
        with open_bag(out) as bag:
            problem = bag.problem
            size = bag.size_bytes
            for m in bag.messages():
                sec, nsec = STAMP.unpack_from(m.data, 4)
                recorded[by_topic[m.topic]].append(sec * 1_000_000_000 + nsec)
        if args.keep:
            print(f"bag kept: {out}")
        else:
            shutil.rmtree(out, ignore_errors=True)

    rows = {}
    for k, stamps in recorded.items():
        got = set(stamps) & wanted
        rows[k] = {"topic": TOPICS[k], "published": len(sent), "recorded": len(stamps), "lost": len(wanted - got),
                   "duplicated": len(stamps) - len(set(stamps)), "foreign": len(set(stamps) - wanted)}
    lost = sum(r["lost"] for r in rows.values())
    print(f"{frames} frames at {args.rate:g} Hz ({len(sent) / span:.2f} Hz sent, {late} frames over a period late) of "
          f"{args.width}x{args.height}, {per_frame / 1e6:.2f} MB per frame ({per_frame * len(sent) / span / 1e6:.1f} "
          f"MB/s), QoS {args.qos}; bag {size / 1e9:.2f} GB{'; ' + problem if problem else ''}")
    print(f"{'topic':44s} {'published':>9s} {'recorded':>9s} {'lost':>6s} {'dup':>5s}")
    for r in rows.values():
        print(f"{r['topic']:44s} {r['published']:9d} {r['recorded']:9d} {r['lost']:6d} {r['duplicated']:5d}")
    print(json.dumps({"bench": "recording", "seconds": args.seconds, "rate_hz": args.rate,
                      "sent_rate_hz": round(len(sent) / span, 3), "late_frames": late, "width": args.width,
                      "height": args.height, "qos": args.qos, "frame_bytes": per_frame, "bag_bytes": size,
                      "problem": problem, "lost": lost, "topics": rows}))
    return 0 if lost == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
