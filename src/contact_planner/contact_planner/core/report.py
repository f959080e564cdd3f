"""A task run on disk: ``summary.json`` (stages, timings, errors, the decomposition) and ``report.html``, one
self-contained page to look at (figures embedded as PNG; no network needed to open it). ROS-free: matplotlib.

A :class:`View` is one picture of a stage's result, given as arrays (metres, the robot base frame):

- ``image``: ``rgb`` (H, W, 3) uint8 — a camera frame;
- ``clouds``: ``clouds`` list of (N, 3), ``labels`` list of str — the segmented objects;
- ``heatmap``: ``points`` (N, 3), ``heat`` (N,) in [0, 1], ``contacts`` (k, 3), ``forces`` (k, 3) [N];
- ``trajectory``: ``positions`` (M, 3) of the object frame, ``waypoints`` (W, 3), optional ``cloud`` (N, 3);
- ``grasp``: ``points`` (N, 3) the object, ``fingertips`` (k, 3), ``forces`` (k, 3) [N], ``palm`` (3,), ``fingers``.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

VIEW_KINDS = ("image", "clouds", "heatmap", "trajectory", "grasp")
MAX_DRAWN_POINTS = 3000  # clouds are subsampled (deterministically) to this many points per picture


@dataclass(frozen=True)
class View:
    kind: str
    title: str
    data: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.kind not in VIEW_KINDS:
            raise ValueError(f"unknown view kind {self.kind!r}; kinds: {', '.join(VIEW_KINDS)}")


def write_run(run_dir: str | Path, summary: dict[str, Any], views: Sequence[View] = ()) -> tuple[Path, Path]:
    """Write ``summary.json`` and ``report.html`` into ``run_dir`` (created); returns their paths."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    summary_path = run_dir / "summary.json"
    summary_path.write_text(json.dumps(summary, indent=2, default=_json_default) + "\n")
    report_path = run_dir / "report.html"
    report_path.write_text(render_html(summary, views))
    return summary_path, report_path


def _json_default(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


# ----------------------------------------------------------------------------------------------------- the page


def render_html(summary: dict[str, Any], views: Sequence[View] = ()) -> str:
    ok = bool(summary.get("success"))
    title = f"{summary.get('instruction', '')!s} — {'success' if ok else 'failed'}"
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>{html.escape(title)}</title>",
        "<style>body{font-family:sans-serif;margin:2em;max-width:1100px}table{border-collapse:collapse}"
        "td,th{border:1px solid #ccc;padding:4px 8px;text-align:left}.ok{color:#080}.bad{color:#b00}"
        "figure{display:inline-block;margin:0.5em;vertical-align:top}figcaption{font-size:90%}</style>",
        "</head><body>",
        f"<h1>{html.escape(str(summary.get('instruction', '')))}</h1>",
        f"<p class='{'ok' if ok else 'bad'}'><b>{'success' if ok else 'failed'}</b>: "
        f"{html.escape(str(summary.get('message', '')))}</p>",
        f"<p>robot {html.escape(str(summary.get('robot', '')))}, backend "
        f"{html.escape(str(summary.get('backend', '')))}, seed {summary.get('seed')}, total "
        f"{_num(summary.get('total_s'))} s, first motion after {_num(summary.get('first_motion_s'))} s</p>",
        _figure(timeline_png(summary.get("stages", [])), "stage timeline"),
        _subtask_table(summary.get("subtasks", [])),
        _stage_table(summary.get("stages", [])),
    ]
    if summary.get("reasoning"):
        parts.append(f"<h2>Reasoning</h2><pre>{html.escape(str(summary['reasoning']))}</pre>")
    if views:
        parts.append("<h2>Views</h2>")
        parts += [_figure(view_png(v), v.title) for v in views]
    parts.append("</body></html>\n")
    return "\n".join(parts)


def _num(value: Any) -> str:
    return "–" if value is None else f"{float(value):.2f}"


def _figure(png: bytes, caption: str) -> str:
    data = base64.b64encode(png).decode()
    return (f"<figure><img src='data:image/png;base64,{data}' alt='{html.escape(caption)}'>"
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def _subtask_table(subtasks: Sequence[dict[str, Any]]) -> str:
    if not subtasks:
        return ""
    keys = sorted({k for s in subtasks for k in s})
    head = "".join(f"<th>{html.escape(k)}</th>" for k in keys)
    rows = "".join(f"<tr><td>{i + 1}</td>" + "".join(f"<td>{html.escape(str(s.get(k, '')))}</td>" for k in keys)
                   + "</tr>" for i, s in enumerate(subtasks))
    return f"<h2>Sub-tasks</h2><table><tr><th>#</th>{head}</tr>{rows}</table>"


def _stage_table(stages: Sequence[dict[str, Any]]) -> str:
    rows = []
    for s in stages:
        label = s["stage"] if s.get("subtask") is None else f"{s['stage']} {s['subtask'] + 1}"
        cls = "ok" if s.get("ok") else "bad"
        detail = ", ".join(f"{k}={v}" for k, v in (s.get("detail") or {}).items())
        rows.append(f"<tr><td>{html.escape(label)}</td><td>{s['duration_s']:.3f}</td><td class='{cls}'>"
                    f"{html.escape(s.get('error_code', ''))}</td><td>{html.escape(s.get('message', ''))}</td>"
                    f"<td>{html.escape(detail)}</td></tr>")
    return ("<h2>Stages</h2><table><tr><th>stage</th><th>time [s]</th><th>code</th><th>message</th>"
            f"<th>detail</th></tr>{''.join(rows)}</table>")


# ----------------------------------------------------------------------------------------------------- figures


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def timeline_png(stages: Sequence[dict[str, Any]]) -> bytes:
    """A Gantt chart of the stages: one bar each, green when it succeeded, red when it failed."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 0.35 * max(len(stages), 1) + 1))
    for row, s in enumerate(stages):
        label = s["stage"] if s.get("subtask") is None else f"{s['stage']} {s['subtask'] + 1}"
        ax.barh(row, max(s["duration_s"], 1e-3), left=s["start_s"], color="#4a4" if s.get("ok") else "#c44")
        ax.text(s["start_s"] + s["duration_s"], row, f" {label} {s['duration_s']:.2f} s", va="center", fontsize=8)
    ax.set_yticks([])
    ax.invert_yaxis()
    ax.set_xlabel("time since the instruction [s]")
    return _png(fig)


def _subsample(points: np.ndarray, *others: np.ndarray) -> tuple[np.ndarray, ...]:
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) <= MAX_DRAWN_POINTS:
        return (points, *others)
    keep = np.linspace(0, len(points) - 1, MAX_DRAWN_POINTS).astype(np.int64)
    return (points[keep], *(np.asarray(o)[keep] for o in others))


def _axes3d(plt):
    fig = plt.figure(figsize=(4.5, 4.5))
    ax = fig.add_subplot(projection="3d")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    return fig, ax


def _equal(ax, *arrays: np.ndarray) -> None:
    pts = np.concatenate([np.asarray(a, dtype=np.float64).reshape(-1, 3) for a in arrays if np.size(a)])
    if not len(pts):
        return
    centre, half = (pts.max(0) + pts.min(0)) / 2, max(float((pts.max(0) - pts.min(0)).max()) / 2, 1e-3)
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)


def _arrows(ax, origins: np.ndarray, vectors: np.ndarray, length_m: float, colour: str) -> None:
    origins, vectors = np.asarray(origins).reshape(-1, 3), np.asarray(vectors).reshape(-1, 3)
    norms = np.linalg.norm(vectors, axis=1)
    if len(origins) and norms.max() > 0:
        scaled = vectors / norms.max() * length_m
        ax.quiver(*origins.T, *scaled.T, color=colour, linewidth=2)


def view_png(view: View) -> bytes:
    plt = _pyplot()
    d = view.data
    if view.kind == "image":
        fig, ax = plt.subplots(figsize=(5, 4))
        ax.imshow(np.asarray(d["rgb"]))
        ax.set_axis_off()
        return _png(fig)
    fig, ax = _axes3d(plt)
    if view.kind == "clouds":
        clouds = [np.asarray(c).reshape(-1, 3) for c in d.get("clouds", [])]
        for cloud, label in zip(clouds, d.get("labels", [""] * len(clouds))):
            (pts,) = _subsample(cloud)
            ax.scatter(*pts.T, s=1, label=label)
        if clouds:
            ax.legend(fontsize=7, markerscale=6)
            _equal(ax, *clouds)
    elif view.kind == "heatmap":
        pts, heat = _subsample(d["points"], np.asarray(d["heat"], dtype=np.float64).ravel())
        ax.scatter(*pts.T, c=heat, cmap="inferno", s=2, vmin=0.0, vmax=1.0)
        contacts = np.asarray(d.get("contacts", np.zeros((0, 3)))).reshape(-1, 3)
        ax.scatter(*contacts.T, c="cyan", s=40, marker="o")
        size = float(np.ptp(pts, axis=0).max()) if len(pts) else 0.1
        _arrows(ax, contacts, d.get("forces", np.zeros((0, 3))), 0.4 * size, "#06c")
        _equal(ax, pts)
    elif view.kind == "trajectory":
        pos = np.asarray(d["positions"]).reshape(-1, 3)
        if "cloud" in d and np.size(d["cloud"]):
            (cloud,) = _subsample(d["cloud"])
            ax.scatter(*cloud.T, s=1, c="#aaa")
        ax.plot(*pos.T, "-", color="#06c")
        way = np.asarray(d.get("waypoints", np.zeros((0, 3)))).reshape(-1, 3)
        ax.scatter(*way.T, c="#c60", s=30, marker="^")
        _equal(ax, pos, way)
    elif view.kind == "grasp":
        (pts,) = _subsample(d["points"])
        ax.scatter(*pts.T, s=1, c="#aaa")
        tips = np.asarray(d["fingertips"]).reshape(-1, 3)
        ax.scatter(*tips.T, c="#c0c", s=40)
        for tip, name in zip(tips, d.get("fingers", [])):
            ax.text(*tip, f" {name}", fontsize=7)
        size = float(np.ptp(pts, axis=0).max()) if len(pts) else 0.1
        _arrows(ax, tips, d.get("forces", np.zeros((0, 3))), 0.4 * size, "#06c")
        if "palm" in d:
            ax.scatter(*np.asarray(d["palm"]).reshape(-1, 3).T, c="k", s=60, marker="s")
        _equal(ax, pts, tips)
    return _png(fig)
