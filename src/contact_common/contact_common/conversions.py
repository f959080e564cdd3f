"""ROS messages ↔ numpy arrays: the one conversion module of the stack.

There is no ``sensor_msgs_py``, ``cv_bridge`` or ``ros2_numpy`` among the ROS 2 Jazzy wheels on PyPI (they are not
published there), so every package converts through here. Sections:

- time: ``builtin_interfaces/Time`` ↔ integer nanoseconds / float seconds (``to_stamp`` accepts all of them);
- PointCloud2: any field layout ↔ structured arrays, plus float32 ``(N, 3)`` helpers and PCL ``rgb`` packing;
- Image: the encodings in :data:`IMAGE_ENCODINGS` ↔ ``(H, W[, C])`` arrays, and depth images → metres;
- CameraInfo ↔ :class:`Intrinsics`;
- geometry: Pose / Transform / PoseArray ↔ 4x4 homogeneous matrices and ``[x, y, z, qx, qy, qz, qw]`` rows;
  ``Point[]`` / ``Vector3[]`` ↔ ``(N, 3)`` arrays, Wrench ↔ ``[fx, fy, fz, tx, ty, tz]``;
- numeric sequence fields (``float32[]``, ``int32[]``, ...) ↔ numpy arrays (:func:`to_sequence`, :func:`from_sequence`).

Conventions: quaternions are ``(x, y, z, w)``, Hamilton, like ``geometry_msgs/Quaternion``; a matrix ``T`` maps
points from the message's child frame (Transform) or pose frame into the parent/header frame, ``p_parent = T @
p_child``; lengths are metres, angles radians, times nanoseconds (int) or seconds (float).

Reading is zero-copy where the layout allows: ``cloud_to_array`` and ``image_to_array`` return numpy views into
``msg.data`` (writing to them writes the message). Data in the non-native byte order is returned as a native-order
copy, so downstream code (torch, OpenCV) never sees a byte-swapped dtype.

Importing this module imports message packages only (no ``rclpy``, no DDS).
"""

from __future__ import annotations

import array
import itertools
import math
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, PoseArray, Quaternion, Transform, Vector3, Wrench
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField

from contact_geometry.rotations import matrix_to_quaternion, quaternion_to_matrix

__all__ = [
    "IMAGE_ENCODINGS",
    "Intrinsics",
    "array_to_cloud",
    "array_to_image",
    "array_to_point_msgs",
    "array_to_pose_array",
    "array_to_vector3_msgs",
    "array_to_wrench",
    "camera_info_to_intrinsics",
    "cloud_to_array",
    "cloud_to_points",
    "cloud_xyz_normals",
    "depth_to_meters",
    "from_sequence",
    "image_to_array",
    "intrinsics_to_camera_info",
    "matrix_to_pose",
    "matrix_to_transform",
    "ns_to_stamp",
    "pack_rgb",
    "point_msgs_to_array",
    "points_to_cloud",
    "pose_array_to_array",
    "pose_to_matrix",
    "stamp_to_ns",
    "stamp_to_sec",
    "to_sequence",
    "to_stamp",
    "transform_to_matrix",
    "unpack_rgb",
    "vector3_msgs_to_array",
    "wrench_to_array",
]

_NATIVE_BIG = sys.byteorder == "big"


# ---------------------------------------------------------------------------------------------------------------
# uint8[] message fields
# ---------------------------------------------------------------------------------------------------------------
#
# rclpy 7.1.6 stores every ``uint8[]`` field (PointCloud2.data, Image.data) as ``array.array('B')``. Its setter
# with field checks off (the default; ROS_PYTHON_CHECK_FIELDS unset) runs ``array.array('B', value)``, and with
# ROS_PYTHON_CHECK_FIELDS=1 it stores an ``array.array`` as-is but checks every element of anything else in
# Python. Measured here for 4.9 MB (640x480 x 16 bytes), median of 10:
#
#   value assigned to msg.data                      checks off     checks on
#   bytes (from ndarray.tobytes())                     0.77 ms     284 ms
#   bytearray                                          1.13 ms     285 ms
#   array.array('B') filled by .frombytes(ndarray)     0.78 ms     0.36 ms
#   memoryview of an ndarray                            163 ms     469 ms
#   the ndarray itself                                  297 ms     rejected
#
# memoryview/ndarray fall back to per-element iteration inside array.array(); bytes costs a copy into bytes
# and another into the array. ``array.array.frombytes`` reads the ndarray's buffer directly (one copy), and is
# the only form that is fast under both settings, so every writer here goes through ``_set_data``. Reading is
# free: ``np.frombuffer(msg.data)`` views the array.array without copying (deserialised messages hold an
# array.array too).
#
# Scalar fields: with checks off, rclpy stores numpy scalars unchecked and then serialises them wrongly (measured:
# np.float32 in a float64 field arrives as 5.3e-315, np.int64 as 1e-323, np.bool_ as False; np.uint32 in a
# uint32 field raises SystemError in serialize_message). So every writer here stores Python int/float/bool
# (``int()``, ``.tolist()``); the test suite re-runs the writers under ROS_PYTHON_CHECK_FIELDS=1 to keep it so.
#
# End to end with this (medians, 2-core CPU): a 640x480 x,y,z,rgb float32 cloud takes 2.6 ms in points_to_cloud
# and 1.1 ms back through cloud_to_points (3.0 ms with NaN removal; cloud_to_array alone is a 0.01 ms view);
# array_to_cloud of the structured array 1.1 ms; 640x480 rgb8 / 16UC1 array_to_image 0.16 / 0.08 ms,
# image_to_array 0.002 ms (a view).


def _set_data(msg: Any, arr: np.ndarray) -> None:
    """Store the bytes of a C-contiguous array in ``msg.data`` (see the timing table above)."""
    data = array.array("B")
    data.frombytes(arr.reshape(-1).view(np.uint8))
    msg.data = data


# ---------------------------------------------------------------------------------------------------------------
# Time
# ---------------------------------------------------------------------------------------------------------------

_NS_PER_S = 1_000_000_000
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1

StampLike = Any
"""What :func:`to_stamp` accepts: ``Time``, int nanoseconds, float seconds, ``None`` or an ``rclpy.time.Time``."""


def ns_to_stamp(ns: int) -> Time:
    """Integer nanoseconds since the epoch (of whatever clock) → ``builtin_interfaces/Time``.

    Negative times are allowed (``sec`` negative, ``nanosec`` always in ``[0, 1e9)``). Raises ``ValueError`` when
    ``sec`` would not fit the message's int32.
    """
    if isinstance(ns, bool) or not isinstance(ns, int | np.integer):
        raise TypeError(f"ns_to_stamp needs integer nanoseconds, got {type(ns).__name__}")
    sec, nanosec = divmod(int(ns), _NS_PER_S)
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise ValueError(f"time {int(ns)} ns is outside builtin_interfaces/Time's int32 seconds range")
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_ns(t: Any) -> int:
    """``builtin_interfaces/Time`` (or anything with ``sec``/``nanosec``, or an ``rclpy.time.Time``) → int ns."""
    if hasattr(t, "sec") and hasattr(t, "nanosec"):
        return int(t.sec) * _NS_PER_S + int(t.nanosec)
    ns = getattr(t, "nanoseconds", None)
    if isinstance(ns, int):
        return ns
    raise TypeError(f"stamp_to_ns needs a builtin_interfaces/Time, got {type(t).__name__}")


def stamp_to_sec(t: Any) -> float:
    """``builtin_interfaces/Time`` → float seconds (about 0.2 µs resolution at today's epoch times)."""
    if hasattr(t, "sec") and hasattr(t, "nanosec"):
        return int(t.sec) + int(t.nanosec) * 1e-9
    return stamp_to_ns(t) * 1e-9


def to_stamp(x: StampLike) -> Time:
    """The stamp argument of every ``*_to_*`` writer here, as a new ``builtin_interfaces/Time``.

    - ``None`` → zero time (the ROS convention for "no stamp");
    - ``Time`` → a copy (so messages never share a mutable stamp);
    - ``int`` (or numpy integer) → **nanoseconds**;
    - ``float`` (or numpy floating) → **seconds**, rounded to the nearest nanosecond;
    - an ``rclpy.time.Time`` (anything with integer ``nanoseconds``; rclpy itself is not imported).
    """
    if x is None:
        return Time()
    if isinstance(x, Time):
        return Time(sec=x.sec, nanosec=x.nanosec)
    if isinstance(x, bool):  # bool is an int: a flag passed by mistake must not become 1 ns
        raise TypeError("to_stamp got a bool")
    if isinstance(x, int | np.integer):
        return ns_to_stamp(int(x))
    if isinstance(x, float | np.floating):
        x = float(x)
        if not math.isfinite(x):
            raise ValueError(f"to_stamp got a non-finite time {x!r} s")
        # Split before scaling: x - floor(x) is exact, so only the fraction is rounded (x * 1e9 would lose
        # ~100 ns more at epoch-sized x).
        sec = math.floor(x)
        return ns_to_stamp(sec * _NS_PER_S + round((x - sec) * 1e9))  # a fraction rounding up to 1 s carries
    ns = getattr(x, "nanoseconds", None)
    if isinstance(ns, int):
        return ns_to_stamp(ns)
    raise TypeError(f"cannot make a stamp from {type(x).__name__}: use Time, int ns, float s or None")


def _header(msg: Any, frame_id: str, stamp: StampLike) -> None:
    msg.header.frame_id = str(frame_id)
    msg.header.stamp = to_stamp(stamp)


# ---------------------------------------------------------------------------------------------------------------
# PointCloud2
# ---------------------------------------------------------------------------------------------------------------

_POINTFIELD_DTYPES: dict[int, np.dtype] = {
    PointField.INT8: np.dtype(np.int8),
    PointField.UINT8: np.dtype(np.uint8),
    PointField.INT16: np.dtype(np.int16),
    PointField.UINT16: np.dtype(np.uint16),
    PointField.INT32: np.dtype(np.int32),
    PointField.UINT32: np.dtype(np.uint32),
    PointField.FLOAT32: np.dtype(np.float32),
    PointField.FLOAT64: np.dtype(np.float64),
}
_DTYPE_POINTFIELDS: dict[tuple[str, int], int] = {
    (dt.kind, dt.itemsize): code for code, dt in _POINTFIELD_DTYPES.items()
}
_POINTFIELD_NAMES = {
    getattr(PointField, n): n for n in ("INT8", "UINT8", "INT16", "UINT16", "INT32", "UINT32", "FLOAT32", "FLOAT64")
}

# points_to_cloud keyword → field names for multi-column extras (the PCL names).
_VECTOR_FIELDS: dict[str, tuple[str, ...]] = {
    "normals": ("normal_x", "normal_y", "normal_z"),
}
_NORMAL_FIELDS = ("normal_x", "normal_y", "normal_z")


def _cloud_dtype(msg: PointCloud2) -> np.dtype:
    """The structured dtype of one point of ``msg`` (itemsize = point_step), in the message's byte order."""
    order = ">" if msg.is_bigendian else "<"
    point_step = int(msg.point_step)
    names: list[str] = []
    formats: list[np.dtype] = []
    offsets: list[int] = []
    for f in msg.fields:
        if not f.name:
            raise ValueError(f"PointCloud2 has a field with an empty name (offset {f.offset})")
        if f.name in names:
            raise ValueError(f"PointCloud2 has the field name {f.name!r} more than once")
        base = _POINTFIELD_DTYPES.get(f.datatype)
        if base is None:
            raise ValueError(
                f"PointCloud2 field {f.name!r} has unknown datatype {f.datatype} "
                f"(known: {', '.join(f'{c}={n}' for c, n in _POINTFIELD_NAMES.items())})"
            )
        if f.count < 1:
            raise ValueError(f"PointCloud2 field {f.name!r} has count {f.count}; it must be at least 1")
        base = base.newbyteorder(order)
        fmt = base if f.count == 1 else np.dtype((base, (int(f.count),)))
        end = int(f.offset) + fmt.itemsize
        if end > point_step:
            raise ValueError(
                f"PointCloud2 point_step {point_step} is too small: field {f.name!r} "
                f"({_POINTFIELD_NAMES[f.datatype]} x{f.count} at offset {f.offset}) ends at byte {end}"
            )
        names.append(f.name)
        formats.append(fmt)
        offsets.append(int(f.offset))
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": point_step})


def cloud_to_array(msg: PointCloud2) -> np.ndarray:
    """PointCloud2 → structured array, one field per PointField (``count > 1`` fields are subarrays).

    Shape ``(H, W)`` for organised clouds (``height != 1``) and ``(W,)`` for ``height == 1``. The result is a view
    into ``msg.data`` (row padding handled with strides; point padding is part of the dtype, itemsize =
    ``point_step``) unless the message's byte order is not native, in which case it is a native-order copy.
    Raises ``ValueError`` for inconsistent messages (sizes, unknown datatype, empty or duplicate names).
    """
    dtype = _cloud_dtype(msg)
    height, width = int(msg.height), int(msg.width)
    point_step, row_step = int(msg.point_step), int(msg.row_step)
    if width * height > 0 and point_step == 0:
        raise ValueError(f"PointCloud2 has {width}x{height} points but point_step 0")
    if row_step < width * point_step:
        raise ValueError(f"PointCloud2 row_step {row_step} is smaller than width * point_step = {width} * {point_step}")
    if len(msg.data) != row_step * height:
        raise ValueError(
            f"PointCloud2 data has {len(msg.data)} bytes, expected row_step * height = {row_step} * {height}"
        )
    if height == 1:
        arr = np.ndarray((width,), dtype, buffer=msg.data, strides=(point_step,))
    else:
        arr = np.ndarray((height, width), dtype, buffer=msg.data, strides=(row_step, point_step))
    if bool(msg.is_bigendian) != _NATIVE_BIG:
        arr = arr.astype(dtype.newbyteorder("="))
    return arr


def _float_fields_finite(arr: np.ndarray) -> bool:
    """True when no floating-point field of a structured array holds NaN or ±inf."""
    dt = arr.dtype
    fields = [(n, *dt.fields[n][:2]) for n in dt.names]
    floats = [(n, f, off) for n, f, off in fields if (f.base if f.subdtype else f).kind == "f"]
    if not floats or arr.size == 0:
        return True
    # Fast path: fields of one float type tiling the whole point exactly (e.g. x,y,z,rgb float32, no padding)
    # → a single isfinite over the contiguous buffer instead of one strided pass per field.
    bases = {f.base if f.subdtype else f for _, f, _ in floats}
    if len(floats) == len(fields) and len(bases) == 1 and arr.flags.c_contiguous:
        spans = sorted((off, off + f.itemsize) for _, f, off in floats)
        tiles = (
            spans[0][0] == 0 and spans[-1][1] == dt.itemsize and all(a[1] == b[0] for a, b in itertools.pairwise(spans))
        )
        base = bases.pop()
        if tiles and all(off % base.itemsize == 0 for off, _ in spans):
            return bool(np.isfinite(arr.reshape(-1).view(base)).all())
    return all(bool(np.isfinite(arr[n]).all()) for n, _, _ in floats)


def array_to_cloud(
    arr: np.ndarray, frame_id: str = "", stamp: StampLike = None, *, is_dense: bool | None = None
) -> PointCloud2:
    """Structured array ``(N,)`` or ``(H, W)`` → PointCloud2 in the array's own layout.

    Fields follow the dtype's field order with the dtype's offsets; ``point_step`` is the dtype's itemsize
    (padding included), ``row_step = width * point_step``. A 1-D array gives ``height = 1``. Fields must be
    INT8..FLOAT64 scalars or 1-D subarrays (→ ``count``). Non-native byte orders are converted, and the message is
    written in this machine's order. ``is_dense`` is computed (no NaN/inf in any float field) unless given.
    ``frame_id`` is the frame the points are expressed in; ``stamp`` is anything :func:`to_stamp` accepts.
    """
    arr = np.asarray(arr)
    dt = arr.dtype
    if dt.names is None:
        raise ValueError(f"array_to_cloud needs a structured array, got dtype {dt}; use points_to_cloud for floats")
    if arr.ndim not in (1, 2):
        raise ValueError(f"array_to_cloud needs shape (N,) or (H, W), got {arr.shape}")
    fields: list[PointField] = []
    swap = False
    for name in dt.names:
        if not name:
            raise ValueError("array_to_cloud: empty field name")
        fdt, offset = dt.fields[name][:2]
        base, shape = fdt.subdtype if fdt.subdtype is not None else (fdt, ())
        if base.names is not None or len(shape) > 1:
            raise ValueError(f"array_to_cloud: field {name!r} ({fdt}) must be a scalar or a 1-D subarray")
        code = _DTYPE_POINTFIELDS.get((base.kind, base.itemsize))
        if code is None:
            raise ValueError(
                f"array_to_cloud: field {name!r} has dtype {base}, which PointField cannot hold "
                f"(int8..uint32, float32, float64)"
            )
        count = int(shape[0]) if shape else 1
        if count < 1:
            raise ValueError(f"array_to_cloud: field {name!r} has an empty subarray")
        swap |= base.itemsize > 1 and not base.isnative
        fields.append(PointField(name=name, offset=int(offset), datatype=code, count=count))
    if swap:
        arr = arr.astype(dt.newbyteorder("="))
    arr = np.ascontiguousarray(arr)
    height, width = (1, arr.shape[0]) if arr.ndim == 1 else arr.shape
    msg = PointCloud2()
    _header(msg, frame_id, stamp)
    msg.height, msg.width = int(height), int(width)
    msg.fields = fields
    msg.is_bigendian = _NATIVE_BIG
    msg.point_step = int(arr.dtype.itemsize)
    msg.row_step = int(width) * int(arr.dtype.itemsize)
    msg.is_dense = bool(_float_fields_finite(arr) if is_dense is None else is_dense)
    _set_data(msg, arr)
    return msg


def _extra_columns(name: str, value: Any, shape: tuple[int, ...]) -> tuple[list[str], np.ndarray]:
    """One ``points_to_cloud`` keyword → (field names, float32 columns of shape (N, k))."""
    n = math.prod(shape)
    v = np.asarray(value)
    if name == "rgb" and v.dtype == np.uint8 and v.ndim >= 2 and v.shape[-1] == 3:
        v = pack_rgb(v)  # (…, 3) colours → one packed float32 column
    elif name in ("rgb", "rgba") and v.dtype == np.uint32:
        v = v.view(np.float32)  # packed colours given as integers: keep the bits
    # reshape(n, k) with k spelled out: reshape(n, -1) cannot infer k when there are no points
    if len(shape) > 1 and v.shape[: len(shape)] == shape:
        v = v.reshape(n, math.prod(v.shape[len(shape) :]))
    elif v.ndim in (1, 2) and v.shape[0] == n:
        v = v.reshape(n, v.shape[1] if v.ndim == 2 else 1)
    else:
        raise ValueError(f"points_to_cloud: {name}= has shape {v.shape}; expected ({n},) or ({n}, k) for {n} points")
    k = v.shape[1]
    if name in _VECTOR_FIELDS:
        names = list(_VECTOR_FIELDS[name])
        if k != len(names):
            raise ValueError(f"points_to_cloud: {name}= needs {len(names)} columns, got {k}")
    elif k == 1:
        names = [name]
    else:
        names = [f"{name}_{i}" for i in range(k)]
    return names, v


def points_to_cloud(
    points: np.ndarray, frame_id: str = "", stamp: StampLike = None, **extra_fields: Any
) -> PointCloud2:
    """Float32 cloud: ``points`` ``(N, 3)`` or organised ``(H, W, 3)`` metres in ``frame_id`` → PointCloud2.

    Fields are ``x, y, z`` then one per extra column, all FLOAT32, packed (point_step = 4 * fields). Each extra
    keyword is ``(N,)`` / ``(N, k)`` (or ``(H, W)`` / ``(H, W, k)`` for organised points) and names its fields:

    - ``normals=`` ``(N, 3)`` → ``normal_x, normal_y, normal_z``;
    - ``rgb=`` packed float32 ``(N,)`` (see :func:`pack_rgb`), packed uint32, or uint8 ``(N, 3)`` (packed here);
    - any other ``name=`` ``(N,)`` → field ``name`` (e.g. ``intensity=``); ``(N, k)`` → ``name_0 … name_{k-1}``.

    Values are cast to float32. ``is_dense`` is False when any value is NaN or infinite.
    """
    pts = np.asarray(points)
    if pts.ndim == 2 and pts.shape[1] == 3:
        shape: tuple[int, ...] = (pts.shape[0],)
    elif pts.ndim == 3 and pts.shape[2] == 3:
        shape = pts.shape[:2]
    else:
        raise ValueError(f"points_to_cloud needs points of shape (N, 3) or (H, W, 3), got {pts.shape}")
    n = math.prod(shape)
    names = ["x", "y", "z"]
    columns = [pts.reshape(n, 3)]
    for key, value in extra_fields.items():
        new_names, cols = _extra_columns(key, value, shape)
        for new in new_names:
            if new in names:
                raise ValueError(f"points_to_cloud: field {new!r} given twice")
        names += new_names
        columns.append(cols)
    # One contiguous float32 block is both the message layout and the fastest input for the finiteness check.
    # Written one column at a time: numpy's (N, 3) → (N, F) strided copy runs a 3-element inner loop per row and
    # is 1.5x slower here (640x480: 1.5 ms vs 0.97 ms).
    block = np.empty((n, len(names)), np.float32)
    col = 0
    for c in columns:
        for j in range(c.shape[1]):
            block[:, col] = c[:, j]
            col += 1
    offsets = [4 * i for i in range(len(names))]
    dtype = np.dtype({"names": names, "formats": [np.float32] * len(names), "offsets": offsets})
    structured = block.view(dtype).reshape(shape)
    return array_to_cloud(structured, frame_id, stamp, is_dense=bool(np.isfinite(block).all()))


def cloud_to_points(
    msg: PointCloud2, fields: Sequence[str] = ("x", "y", "z"), *, remove_nans: bool = True
) -> np.ndarray:
    """PointCloud2 → ``(N, len(fields))`` float32 array (a copy), organised clouds flattened row by row.

    A field with ``count > 1`` contributes ``count`` columns. ``remove_nans`` drops every row with a NaN or
    infinite value in any requested column (invalid returns of depth cameras are NaN points). Raises
    ``ValueError`` naming requested fields the cloud lacks.
    """
    if isinstance(fields, str):
        fields = (fields,)
    fields = tuple(fields)
    if not fields:
        raise ValueError("cloud_to_points needs at least one field")
    arr = cloud_to_array(msg).reshape(-1)
    available = arr.dtype.names or ()
    missing = [f for f in fields if f not in available]
    if missing:
        raise ValueError(f"PointCloud2 lacks field(s) {', '.join(missing)}; it has: {', '.join(available) or '(none)'}")
    if len(set(fields)) != len(fields):
        raise ValueError(f"cloud_to_points: fields repeated in {fields}")
    widths = [int(np.prod(arr.dtype.fields[f][0].shape, dtype=np.int64)) for f in fields]
    out = np.empty((arr.shape[0], sum(widths)), np.float32)
    col = 0
    # Per-field strided copies, correct for any dtype/offset mix; for 640x480 x,y,z of an xyzrgb cloud 1.07 ms
    # against 1.43 ms for numpy.lib.recfunctions.structured_to_unstructured(copy=True).
    for f, w in zip(fields, widths):
        out[:, col : col + w] = arr[f].reshape(-1, w)
        col += w
    if remove_nans and out.size:
        out = _finite_rows(out)
    return out


def _finite_rows(a: np.ndarray) -> np.ndarray:
    """Rows of a 2-D array without NaN/inf (``a`` itself when all rows are finite).

    ``isfinite(a).all(axis=1)`` and ``a[mask]`` each take 3-4 ms for 640x480x3 here (row-wise inner loops of
    length 3); AND-ing columns and ``np.compress`` take 0.4 and 0.6 ms for the same result.
    """
    finite = np.isfinite(a)
    keep = finite[:, 0].copy()
    for j in range(1, a.shape[1]):
        keep &= finite[:, j]
    return a if keep.all() else np.compress(keep, a, axis=0)


def cloud_xyz_normals(msg: PointCloud2, *, remove_nans: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """PointCloud2 with x, y, z, normal_x, normal_y, normal_z → (points (N, 3), normals (N, 3)) float32.

    Points are metres in ``msg.header.frame_id``; normals are unit vectors in the same frame (as stored).
    ``remove_nans`` drops points whose position or normal is not finite, keeping the two arrays aligned.
    """
    needed = ("x", "y", "z", *_NORMAL_FIELDS)
    available = tuple(_cloud_dtype(msg).names or ())
    missing = [f for f in needed if f not in available]
    if missing:
        raise ValueError(
            f"cloud_xyz_normals needs fields {', '.join(needed)}; missing: {', '.join(missing)} "
            f"(the cloud has: {', '.join(available) or '(none)'})"
        )
    both = cloud_to_points(msg, needed, remove_nans=remove_nans)
    return np.ascontiguousarray(both[:, :3]), np.ascontiguousarray(both[:, 3:])


def pack_rgb(rgb: np.ndarray) -> np.ndarray:
    """uint8 colours ``(..., 3)`` (R, G, B) → float32 ``(...)`` in the PCL packing (0x00RRGGBB bits as float32).

    Such floats are tiny or denormal, never NaN, so packed colours do not make a cloud non-dense.
    """
    c = np.asarray(rgb)
    if c.ndim < 1 or c.shape[-1] != 3:
        raise ValueError(f"pack_rgb needs shape (..., 3), got {c.shape}")
    if c.dtype != np.uint8:
        if c.dtype.kind not in "iu" or (c.size and (c.min() < 0 or c.max() > 255)):
            raise ValueError(f"pack_rgb needs uint8 colours 0..255, got dtype {c.dtype}")
        c = c.astype(np.uint8)
    c = c.astype(np.uint32)
    packed = (c[..., 0] << 16) | (c[..., 1] << 8) | c[..., 2]
    return packed.astype(np.uint32).view(np.float32)


def unpack_rgb(packed: np.ndarray) -> np.ndarray:
    """PCL-packed float32 colours ``(...)`` (or their uint32 bits) → uint8 ``(..., 3)`` (R, G, B)."""
    p = np.asarray(packed)
    if p.dtype == np.float32:
        bits = p.view(np.uint32) if p.dtype.isnative else p.astype(np.float32).view(np.uint32)
    elif p.dtype == np.uint32:
        bits = p
    else:
        # A float64 copy of packed colours has lost the bit pattern: refuse instead of returning noise.
        raise ValueError(f"unpack_rgb needs the packed float32 (or uint32) values, got dtype {p.dtype}")
    out = np.empty((*p.shape, 3), np.uint8)
    out[..., 0] = (bits >> 16) & 0xFF
    out[..., 1] = (bits >> 8) & 0xFF
    out[..., 2] = bits & 0xFF
    return out


# ---------------------------------------------------------------------------------------------------------------
# Image
# ---------------------------------------------------------------------------------------------------------------

IMAGE_ENCODINGS: dict[str, tuple[np.dtype, int]] = {
    "rgb8": (np.dtype(np.uint8), 3),
    "bgr8": (np.dtype(np.uint8), 3),
    "rgba8": (np.dtype(np.uint8), 4),
    "bgra8": (np.dtype(np.uint8), 4),
    "mono8": (np.dtype(np.uint8), 1),
    "mono16": (np.dtype(np.uint16), 1),
    "8UC1": (np.dtype(np.uint8), 1),
    "8UC3": (np.dtype(np.uint8), 3),
    "16UC1": (np.dtype(np.uint16), 1),
    "32FC1": (np.dtype(np.float32), 1),
    "32SC1": (np.dtype(np.int32), 1),  # e.g. instance-segmentation ids
}
"""Supported ``sensor_msgs/Image`` encodings → (pixel element dtype, channels)."""


def _encoding(encoding: str) -> tuple[np.dtype, int]:
    spec = IMAGE_ENCODINGS.get(encoding)
    if spec is None:
        raise ValueError(f"unsupported image encoding {encoding!r}; supported: {', '.join(IMAGE_ENCODINGS)}")
    return spec


def image_to_array(msg: Image) -> np.ndarray:
    """Image → ``(H, W, C)`` array for multi-channel encodings, ``(H, W)`` for single-channel ones.

    Channel order is the encoding's (``bgr8`` stays BGR). A view into ``msg.data`` (rows may be strided when
    ``step`` has padding; use ``np.ascontiguousarray`` where a library needs packed rows), or a native-order copy
    when ``is_bigendian`` differs from this machine. Raises ``ValueError`` for unknown encodings and sizes that do
    not add up.
    """
    dtype, channels = _encoding(msg.encoding)
    height, width, step = int(msg.height), int(msg.width), int(msg.step)
    row_bytes = width * channels * dtype.itemsize
    if step < row_bytes:
        raise ValueError(f"Image step {step} is smaller than width * channels * bytes = {row_bytes} ({msg.encoding})")
    if len(msg.data) != step * height:
        raise ValueError(f"Image data has {len(msg.data)} bytes, expected step * height = {step} * {height}")
    swap = dtype.itemsize > 1 and bool(msg.is_bigendian) != _NATIVE_BIG
    dtype = dtype.newbyteorder(">" if msg.is_bigendian else "<")
    pixel = channels * dtype.itemsize
    if channels == 1:
        arr = np.ndarray((height, width), dtype, buffer=msg.data, strides=(step, pixel))
    else:
        arr = np.ndarray((height, width, channels), dtype, buffer=msg.data, strides=(step, pixel, dtype.itemsize))
    if swap:
        arr = arr.astype(dtype.newbyteorder("="))
    return arr


def array_to_image(arr: np.ndarray, encoding: str, frame_id: str = "", stamp: StampLike = None) -> Image:
    """``(H, W)`` / ``(H, W, 1)`` (single channel) or ``(H, W, C)`` array → Image with packed rows.

    The dtype must be the encoding's exactly (e.g. uint16 for ``16UC1``, float32 for ``32FC1``): no silent casts.
    ``frame_id`` is the camera's optical frame; ``stamp`` anything :func:`to_stamp` accepts.
    """
    dtype, channels = _encoding(encoding)
    a = np.asarray(arr)
    if a.dtype.kind != dtype.kind or a.dtype.itemsize != dtype.itemsize:
        raise ValueError(f"encoding {encoding!r} needs {dtype} pixels, got {a.dtype}")
    if channels == 1 and a.ndim == 3 and a.shape[2] == 1:
        a = a[:, :, 0]
    expected = "(H, W)" if channels == 1 else f"(H, W, {channels})"
    if (channels == 1 and a.ndim != 2) or (channels > 1 and (a.ndim != 3 or a.shape[2] != channels)):
        raise ValueError(f"encoding {encoding!r} needs shape {expected}, got {a.shape}")
    if not a.dtype.isnative:
        a = a.astype(a.dtype.newbyteorder("="))
    a = np.ascontiguousarray(a)
    msg = Image()
    _header(msg, frame_id, stamp)
    msg.height, msg.width = int(a.shape[0]), int(a.shape[1])
    msg.encoding = encoding
    msg.is_bigendian = int(_NATIVE_BIG)
    msg.step = int(a.shape[1]) * channels * dtype.itemsize
    _set_data(msg, a)
    return msg


def depth_to_meters(msg_or_array: Image | np.ndarray, encoding: str | None = None) -> np.ndarray:
    """Depth image → float32 ``(H, W)`` metres along the optical axis, invalid pixels NaN (always a new array).

    ``16UC1``/``mono16`` hold millimetres, 0 meaning "no return"; ``32FC1`` holds metres, where 0, negative,
    NaN and ±inf are all invalid. For an array without ``encoding``, uint16 means millimetres and floats mean
    metres.
    """
    if isinstance(msg_or_array, Image):
        if encoding is not None and encoding != msg_or_array.encoding:
            raise ValueError(f"depth_to_meters: encoding {encoding!r} given for a {msg_or_array.encoding!r} image")
        encoding = msg_or_array.encoding
        depth = image_to_array(msg_or_array)
    else:
        depth = np.asarray(msg_or_array)
        if encoding is None:
            if depth.dtype == np.uint16:
                encoding = "16UC1"
            elif depth.dtype.kind == "f":
                encoding = "32FC1"
            else:
                raise ValueError(f"depth_to_meters: cannot tell the unit of a {depth.dtype} array; pass encoding=")
        if depth.ndim == 3 and depth.shape[2] == 1:
            depth = depth[:, :, 0]
    if encoding not in ("16UC1", "mono16", "32FC1"):
        raise ValueError(f"depth_to_meters: unsupported depth encoding {encoding!r} (16UC1, mono16, 32FC1)")
    if depth.ndim != 2:
        raise ValueError(f"depth_to_meters needs a single-channel (H, W) image, got shape {depth.shape}")
    if encoding in ("16UC1", "mono16"):
        if depth.dtype.kind != "u" or depth.dtype.itemsize != 2:
            raise ValueError(f"depth_to_meters: {encoding} depth must be uint16 millimetres, got {depth.dtype}")
        out = depth.astype(np.float32)
        out /= np.float32(1000.0)
        out[depth == 0] = np.nan
    else:  # 32FC1
        if depth.dtype.kind != "f":
            raise ValueError(f"depth_to_meters: 32FC1 depth must be float metres, got {depth.dtype}")
        out = depth.astype(np.float32)  # always a copy: the NaNs below must not reach the message
        with np.errstate(invalid="ignore"):
            out[~(np.isfinite(out) & (out > 0))] = np.nan
    return out


# ---------------------------------------------------------------------------------------------------------------
# CameraInfo
# ---------------------------------------------------------------------------------------------------------------


def _frozen_f64(value: Any, shape: tuple[int, ...] | None, name: str) -> np.ndarray:
    """Read-only float64 copy of ``value`` with ``shape`` (a flat array of the same size is reshaped); None = 1-D."""
    a = np.array(value, dtype=np.float64)  # always a copy, so the caller's array cannot change ours
    if shape is None:
        a = a.reshape(-1)
    elif a.shape != shape:
        if a.size != math.prod(shape):
            raise ValueError(f"Intrinsics.{name} needs shape {shape}, got {a.shape}")
        a = a.reshape(shape)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Intrinsics:
    """Pinhole camera model of ``sensor_msgs/CameraInfo``, in pixels (pixel centres at integer coordinates).

    ``k`` 3x3 camera matrix, ``d`` distortion coefficients of ``distortion_model``, ``r`` 3x3 rectification
    rotation, ``p`` 3x4 projection of the rectified image; ``frame_id`` is the optical frame (z forward, x right,
    y down). Arrays are float64 and read-only. ``r`` defaults to identity, ``p`` to ``[k | 0]``, ``d`` to five
    zeros (no distortion).
    """

    width: int
    height: int
    k: np.ndarray
    d: np.ndarray = field(default_factory=lambda: np.zeros(5))
    distortion_model: str = "plumb_bob"
    r: np.ndarray = field(default_factory=lambda: np.eye(3))
    p: np.ndarray | None = None
    frame_id: str = ""

    def __post_init__(self) -> None:
        k = _frozen_f64(self.k, (3, 3), "k")
        p = np.hstack([k, np.zeros((3, 1))]) if self.p is None else self.p
        values = {
            "width": int(self.width),
            "height": int(self.height),
            "k": k,
            "d": _frozen_f64(self.d, None, "d"),
            "r": _frozen_f64(self.r, (3, 3), "r"),
            "p": _frozen_f64(p, (3, 4), "p"),
            "distortion_model": str(self.distortion_model),
            "frame_id": str(self.frame_id),
        }
        for name, value in values.items():
            object.__setattr__(self, name, value)
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"Intrinsics need a positive image size, got {self.width}x{self.height}")
        if not (np.isfinite(k).all() and self.fx > 0 and self.fy > 0):
            raise ValueError(f"Intrinsics need finite focal lengths > 0, got K = {k.tolist()}")

    @property
    def fx(self) -> float:
        """Focal length along x, pixels."""
        return float(self.k[0, 0])

    @property
    def fy(self) -> float:
        """Focal length along y, pixels."""
        return float(self.k[1, 1])

    @property
    def cx(self) -> float:
        """Principal point x, pixels."""
        return float(self.k[0, 2])

    @property
    def cy(self) -> float:
        """Principal point y, pixels."""
        return float(self.k[1, 2])

    @classmethod
    def from_fov(cls, width: int, height: int, fov_y_rad: float, frame_id: str = "") -> Intrinsics:
        """Ideal pinhole camera (square pixels, no distortion) with vertical field of view ``fov_y_rad``.

        The field of view spans the outer pixel edges (as in OpenGL / pybullet projections), so
        ``fy = (height / 2) / tan(fov_y / 2)`` and, with pixel centres at integer coordinates, the principal point
        is the image centre ``((width - 1) / 2, (height - 1) / 2)``.
        """
        if not 0.0 < fov_y_rad < math.pi:
            raise ValueError(f"fov_y_rad must be in (0, pi), got {fov_y_rad}")
        f = 0.5 * height / math.tan(0.5 * fov_y_rad)
        k = np.array([[f, 0.0, 0.5 * (width - 1)], [0.0, f, 0.5 * (height - 1)], [0.0, 0.0, 1.0]])
        return cls(width, height, k, frame_id=frame_id)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Intrinsics):
            return NotImplemented
        return (self.width, self.height, self.distortion_model, self.frame_id) == (
            other.width,
            other.height,
            other.distortion_model,
            other.frame_id,
        ) and all(np.array_equal(getattr(self, n), getattr(other, n)) for n in ("k", "d", "r", "p"))

    def __hash__(self) -> int:
        arrays = tuple(getattr(self, n).tobytes() for n in ("k", "d", "r", "p"))
        return hash((self.width, self.height, self.distortion_model, self.frame_id, arrays))


def camera_info_to_intrinsics(msg: CameraInfo) -> Intrinsics:
    """CameraInfo → :class:`Intrinsics`; ``frame_id`` from the header.

    Raises ``ValueError`` for an uncalibrated message (K all zero) or a zero image size. An all-zero R or P
    (left unset by some drivers of monocular cameras) becomes identity / ``[K | 0]``.
    """
    k = np.asarray(msg.k, dtype=np.float64).reshape(3, 3)
    if not np.any(k):
        raise ValueError(f"CameraInfo ({msg.header.frame_id!r}) has an all-zero K: the camera is not calibrated")
    if msg.width == 0 or msg.height == 0:
        raise ValueError(f"CameraInfo ({msg.header.frame_id!r}) has image size {msg.width}x{msg.height}")
    r = np.asarray(msg.r, dtype=np.float64).reshape(3, 3)
    p = np.asarray(msg.p, dtype=np.float64).reshape(3, 4)
    return Intrinsics(
        width=int(msg.width),
        height=int(msg.height),
        k=k,
        d=np.asarray(msg.d, dtype=np.float64),
        distortion_model=msg.distortion_model,
        r=r if np.any(r) else np.eye(3),
        p=p if np.any(p) else None,
        frame_id=msg.header.frame_id,
    )


def intrinsics_to_camera_info(intr: Intrinsics, stamp: StampLike = None) -> CameraInfo:
    """:class:`Intrinsics` → CameraInfo (no binning, full-image ROI), header frame = ``intr.frame_id``."""
    msg = CameraInfo()
    _header(msg, intr.frame_id, stamp)
    msg.width, msg.height = int(intr.width), int(intr.height)
    msg.distortion_model = intr.distortion_model
    msg.d = array.array("d", intr.d.tolist())
    # Writable copies: the Intrinsics arrays are read-only and a message must stay mutable.
    msg.k = np.array(intr.k, dtype=np.float64).reshape(9)
    msg.r = np.array(intr.r, dtype=np.float64).reshape(9)
    msg.p = np.array(intr.p, dtype=np.float64).reshape(12)
    return msg


# ---------------------------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------------------------

_ORTHONORMAL_TOL = 1e-3  # max |RᵀR - I| accepted as "a rotation with numerical drift" by matrix_to_pose


def _nearest_rotation(m: np.ndarray, what: str) -> np.ndarray:
    """Closest rotation (Frobenius norm) to a nearly orthonormal 3x3 matrix; rejects reflections and scalings."""
    if not np.isfinite(m).all():
        raise ValueError(f"{what}: matrix is not finite")
    err = float(np.abs(m.T @ m - np.eye(3)).max())
    if err > _ORTHONORMAL_TOL or np.linalg.det(m) <= 0.0:
        det = float(np.linalg.det(m))
        raise ValueError(f"{what}: the 3x3 block is not a rotation (|RᵀR - I| = {err:.3g}, det = {det:.3g})")
    u, _, vt = np.linalg.svd(m)
    return u @ vt


def _homogeneous(t: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Validated (rotation 3x3, translation 3) of a (4, 4) or (3, 4) rigid transform."""
    m = np.asarray(t, dtype=np.float64)
    if m.shape not in ((4, 4), (3, 4)):
        raise ValueError(f"{what} needs a (4, 4) or (3, 4) matrix, got shape {m.shape}")
    if m.shape == (4, 4) and not np.allclose(m[3], (0.0, 0.0, 0.0, 1.0), atol=1e-9):
        raise ValueError(f"{what}: bottom row must be [0, 0, 0, 1], got {m[3].tolist()}")
    if not np.isfinite(m[:3, 3]).all():
        raise ValueError(f"{what}: translation is not finite")
    return _nearest_rotation(m[:3, :3], what), m[:3, 3]


def _matrix(position: Any, orientation: Any) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = quaternion_to_matrix([orientation.x, orientation.y, orientation.z, orientation.w])
    out[:3, 3] = (position.x, position.y, position.z)
    return out


def pose_to_matrix(pose: Pose | Any) -> np.ndarray:
    """Pose (or anything with a ``.pose``, e.g. PoseStamped) → 4x4 float64 ``T`` with ``p_frame = T @ p_body``.

    The quaternion is normalised; a zero or NaN one raises ``ValueError``.
    """
    p = pose.pose if hasattr(pose, "pose") else pose
    return _matrix(p.position, p.orientation)


def matrix_to_pose(t: np.ndarray) -> Pose:
    """4x4 (or 3x4) rigid transform → Pose; the rotation is re-orthonormalised, the quaternion has w ≥ 0.

    Raises ``ValueError`` when the 3x3 block is not a rotation up to numerical drift (scaling, reflection).
    """
    rot, trans = _homogeneous(t, "matrix_to_pose")
    x, y, z, w = matrix_to_quaternion(rot).tolist()
    tx, ty, tz = trans.tolist()
    return Pose(position=Point(x=tx, y=ty, z=tz), orientation=Quaternion(x=x, y=y, z=z, w=w))


def transform_to_matrix(transform: Transform | Any) -> np.ndarray:
    """Transform (or TransformStamped) → 4x4 ``T`` mapping child-frame points into the parent frame."""
    tf = transform.transform if hasattr(transform, "transform") else transform
    return _matrix(tf.translation, tf.rotation)


def matrix_to_transform(t: np.ndarray) -> Transform:
    """4x4 (or 3x4) rigid transform → Transform (re-orthonormalised, w ≥ 0), like :func:`matrix_to_pose`."""
    rot, trans = _homogeneous(t, "matrix_to_transform")
    x, y, z, w = matrix_to_quaternion(rot).tolist()
    tx, ty, tz = trans.tolist()
    return Transform(translation=Vector3(x=tx, y=ty, z=tz), rotation=Quaternion(x=x, y=y, z=z, w=w))


def pose_array_to_array(msg: PoseArray) -> np.ndarray:
    """PoseArray → ``(N, 7)`` float64 rows ``[x, y, z, qx, qy, qz, qw]``, values as stored in the message."""
    rows = [
        (p.position.x, p.position.y, p.position.z, p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w)
        for p in msg.poses
    ]
    return np.array(rows, dtype=np.float64).reshape(-1, 7)


def array_to_pose_array(
    arr: np.ndarray | Iterable[Sequence[float]], frame_id: str = "", stamp: StampLike = None
) -> PoseArray:
    """``(N, 7)`` rows ``[x, y, z, qx, qy, qz, qw]`` (metres in ``frame_id``) → PoseArray.

    Quaternions are normalised; a zero or non-finite one raises ``ValueError`` naming its row.
    """
    a = np.asarray(arr, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 7:
        raise ValueError(f"array_to_pose_array needs shape (N, 7) [x, y, z, qx, qy, qz, qw], got {a.shape}")
    q = a[:, 3:]
    norm = np.linalg.norm(q, axis=1)
    bad = ~(np.isfinite(q).all(axis=1) & (norm > 1e-12))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"array_to_pose_array: row {i} has a zero or non-finite quaternion {q[i].tolist()}")
    a = np.concatenate([a[:, :3], q / norm[:, None]], axis=1)
    msg = PoseArray()
    _header(msg, frame_id, stamp)
    msg.poses = [
        Pose(position=Point(x=x, y=y, z=z), orientation=Quaternion(x=qx, y=qy, z=qz, w=qw))
        for x, y, z, qx, qy, qz, qw in a.tolist()
    ]
    return msg


# ---------------------------------------------------------------------------------------------------------------
# Point[] / Vector3[] / Wrench and numeric sequences
# ---------------------------------------------------------------------------------------------------------------


def _rows3(arr: Any, what: str) -> list[list[float]]:
    a = np.asarray(arr, dtype=np.float64)
    if a.size == 0:
        return []
    if a.ndim != 2 or a.shape[1] != 3:
        raise ValueError(f"{what} needs shape (N, 3), got {a.shape}")
    return a.tolist()


def array_to_point_msgs(arr: np.ndarray | Iterable[Sequence[float]]) -> list[Point]:
    """``(N, 3)`` metres → a list of ``geometry_msgs/Point`` (for ``Point[]`` fields)."""
    return [Point(x=x, y=y, z=z) for x, y, z in _rows3(arr, "array_to_point_msgs")]


def point_msgs_to_array(points: Iterable[Any]) -> np.ndarray:
    """``Point[]`` (anything with x, y, z) → ``(N, 3)`` float64."""
    return np.array([(p.x, p.y, p.z) for p in points], dtype=np.float64).reshape(-1, 3)


def array_to_vector3_msgs(arr: np.ndarray | Iterable[Sequence[float]]) -> list[Vector3]:
    """``(N, 3)`` → a list of ``geometry_msgs/Vector3`` (for ``Vector3[]`` fields)."""
    return [Vector3(x=x, y=y, z=z) for x, y, z in _rows3(arr, "array_to_vector3_msgs")]


def vector3_msgs_to_array(vectors: Iterable[Any]) -> np.ndarray:
    """``Vector3[]`` → ``(N, 3)`` float64."""
    return point_msgs_to_array(vectors)


def array_to_wrench(w: np.ndarray | Sequence[float]) -> Wrench:
    """``[fx, fy, fz, tx, ty, tz]`` (N, N m) → ``geometry_msgs/Wrench``."""
    a = np.asarray(w, dtype=np.float64).reshape(-1)
    if a.shape != (6,):
        raise ValueError(f"array_to_wrench needs 6 values [fx, fy, fz, tx, ty, tz], got {a.shape}")
    fx, fy, fz, tx, ty, tz = a.tolist()
    return Wrench(force=Vector3(x=fx, y=fy, z=fz), torque=Vector3(x=tx, y=ty, z=tz))


def wrench_to_array(w: Any) -> np.ndarray:
    """``geometry_msgs/Wrench`` → ``[fx, fy, fz, tx, ty, tz]`` float64."""
    f, t = w.force, w.torque
    return np.array([f.x, f.y, f.z, t.x, t.y, t.z], dtype=np.float64)


_SEQUENCE_TYPECODES = {"float32": "f", "float64": "d", "int8": "b", "uint8": "B", "int16": "h", "uint16": "H",
                       "int32": "i", "uint32": "I", "int64": "q", "uint64": "Q"}


def to_sequence(values: Any, dtype: str) -> array.array:
    """A numpy array (any shape, flattened) → ``array.array`` for a ``<dtype>[]`` message field.

    rclpy keeps numeric sequences as ``array.array``; building one with ``frombytes`` copies the buffer once
    instead of converting element by element (see the ``uint8[]`` notes above). ``dtype`` is the field's type
    name (``float32``, ``int32``, ...); values are cast to it.
    """
    code = _SEQUENCE_TYPECODES.get(dtype)
    if code is None:
        raise ValueError(f"to_sequence: unsupported element type {dtype!r} (known: {', '.join(_SEQUENCE_TYPECODES)})")
    out = array.array(code)
    a = np.ascontiguousarray(np.asarray(values).reshape(-1), dtype=np.dtype(dtype))
    if out.itemsize != a.itemsize:  # array.array sizes are the C types': guard against an odd platform
        return array.array(code, a.tolist())
    out.frombytes(a.view(np.uint8).tobytes())
    return out


def from_sequence(values: Any, dtype: str | np.dtype | None = None) -> np.ndarray:
    """A message sequence field (``array.array``, list, bytes for ``uint8[]``) → a 1-D numpy array (a copy)."""
    if isinstance(values, bytes | bytearray):
        return np.frombuffer(values, dtype=np.uint8).copy()
    if isinstance(values, array.array):
        a = np.frombuffer(values, dtype=np.dtype(values.typecode)).copy() if len(values) else np.zeros(
            0, np.dtype(values.typecode))
    else:
        a = np.asarray(list(values))
    return a.astype(dtype) if dtype is not None else a
