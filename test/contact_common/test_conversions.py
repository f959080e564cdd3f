"""contact_common.conversions: property-based round trips for every conversion, and every ValueError path.

Reference messages are built by hand here (fields, byte order, row padding written out byte by byte), so a
round trip through the module's own writer is never the only evidence that its reader is right.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from fractions import Fraction

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Pose, PoseArray, PoseStamped, Quaternion, Transform, TransformStamped, Vector3
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from sensor_msgs.msg import CameraInfo, Image, PointCloud2, PointField

from contact_common.conversions import (
    IMAGE_ENCODINGS,
    Intrinsics,
    array_to_cloud,
    array_to_image,
    array_to_pose_array,
    camera_info_to_intrinsics,
    cloud_to_array,
    cloud_to_points,
    cloud_xyz_normals,
    depth_to_meters,
    image_to_array,
    intrinsics_to_camera_info,
    matrix_to_pose,
    matrix_to_transform,
    ns_to_stamp,
    pack_rgb,
    points_to_cloud,
    pose_array_to_array,
    pose_to_matrix,
    stamp_to_ns,
    stamp_to_sec,
    to_stamp,
    transform_to_matrix,
    unpack_rgb,
)
from contact_geometry.rotations import quaternion_to_matrix
from contact_geometry.testing import same_rotation, translations, unit_quaternions

PROPERTY = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FEW = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])

# sensor_msgs/PointField datatype codes, written out from the message definition (not taken from the module).
POINTFIELD_CODES = {
    np.dtype("i1"): 1,
    np.dtype("u1"): 2,
    np.dtype("i2"): 3,
    np.dtype("u2"): 4,
    np.dtype("i4"): 5,
    np.dtype("u4"): 6,
    np.dtype("f4"): 7,
    np.dtype("f8"): 8,
}
SPECIAL_FLOATS = [math.nan, math.inf, -math.inf, -0.0, 0.0]
BIG = sys.byteorder == "big"


# ---------------------------------------------------------------------------------------------------------------
# strategies and hand-built messages
# ---------------------------------------------------------------------------------------------------------------

field_names = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_0123456789XYZ", min_size=1, max_size=8)


@st.composite
def cloud_dtypes(draw: st.DrawFn) -> np.dtype:
    """Native structured dtypes: random field types, names, counts, gaps, trailing padding and field order."""
    n = draw(st.integers(1, 5))
    names = draw(st.lists(field_names, min_size=n, max_size=n, unique=True))
    formats, offsets, offset = [], [], 0
    for _ in names:
        base = draw(st.sampled_from(list(POINTFIELD_CODES)))
        count = draw(st.integers(1, 3))
        fmt = base if count == 1 else np.dtype((base, (count,)))
        offset += draw(st.integers(0, 5))  # gap before the field
        formats.append(fmt)
        offsets.append(offset)
        offset += fmt.itemsize
    itemsize = offset + draw(st.integers(0, 8))
    order = draw(st.permutations(range(n)))  # dtype (= PointField) order need not follow the offsets
    return np.dtype(
        {
            "names": [names[i] for i in order],
            "formats": [formats[i] for i in order],
            "offsets": [offsets[i] for i in order],
            "itemsize": itemsize,
        }
    )


cloud_shapes = st.one_of(
    st.tuples(st.integers(0, 25)),  # unorganised, including 0 points
    st.tuples(st.sampled_from([0, 2, 3, 4]), st.integers(0, 6)),  # organised (height != 1)
)


@st.composite
def structured_arrays(draw: st.DrawFn, dtype: np.dtype | None = None, shape: tuple[int, ...] | None = None):
    """Structured arrays filled with random bytes (every bit pattern, NaN payloads included) plus NaN/±inf/-0."""
    dtype = draw(cloud_dtypes()) if dtype is None else dtype
    shape = draw(cloud_shapes) if shape is None else shape
    n = math.prod(shape)
    raw = draw(st.binary(min_size=n * dtype.itemsize, max_size=n * dtype.itemsize))
    arr = np.frombuffer(raw, dtype=dtype, count=n).copy().reshape(shape)
    for name in dtype.names:
        if dtype.fields[name][0].base.kind == "f" and n:
            column = arr[name]  # a strided view; reshape(-1) would be a copy, so index it with unravelled indices
            for i, v in draw(st.lists(st.tuples(st.integers(0, column.size - 1), st.sampled_from(SPECIAL_FLOATS)))):
                column[np.unravel_index(i, column.shape)] = v
    return arr


def pointfields(dtype: np.dtype) -> list[PointField]:
    fields = []
    for name in dtype.names:
        fdt, offset = dtype.fields[name][:2]
        code = POINTFIELD_CODES[fdt.base.newbyteorder("=")]
        fields.append(PointField(name=name, offset=offset, datatype=code, count=fdt.shape[0] if fdt.shape else 1))
    return fields


def hand_cloud(values: np.ndarray, *, bigendian: bool, row_pad: int = 0, pad_byte: int = 0xEE) -> PointCloud2:
    """A PointCloud2 written byte by byte: rows of points in the requested byte order, each followed by padding."""
    wire_dtype = values.dtype.newbyteorder(">" if bigendian else "<")
    wire = values.astype(wire_dtype)
    height, width = (1, values.shape[0]) if values.ndim == 1 else values.shape
    rows = wire.reshape(height, width)
    data = b"".join(rows[i].tobytes() + bytes([pad_byte]) * row_pad for i in range(height))
    return PointCloud2(
        height=height,
        width=width,
        fields=pointfields(values.dtype),
        is_bigendian=bigendian,
        point_step=values.dtype.itemsize,
        row_step=width * values.dtype.itemsize + row_pad,
        data=data,
        is_dense=False,
    )


def assert_same_fields(got: np.ndarray, want: np.ndarray) -> None:
    """Same shape, field names, offsets and bit-identical values (NaN payloads included), in native order."""
    assert got.shape == want.shape
    assert got.dtype.names == want.dtype.names
    for name in want.dtype.names:
        g_dt, g_off = got.dtype.fields[name][:2]
        w_dt, w_off = want.dtype.fields[name][:2]
        assert g_off == w_off, name
        assert g_dt.isnative or g_dt.base.itemsize == 1, name
        assert g_dt.newbyteorder("=") == w_dt.newbyteorder("="), name
        w_native = want[name].astype(w_dt.base.newbyteorder("="))
        assert np.ascontiguousarray(got[name]).tobytes() == np.ascontiguousarray(w_native).tobytes(), name


def all_float_fields_finite(arr: np.ndarray) -> bool:
    """Reference for is_dense, element by element in plain Python."""
    for name in arr.dtype.names:
        if arr.dtype.fields[name][0].base.kind == "f" and not all(
            math.isfinite(v) for v in arr[name].reshape(-1).tolist()
        ):
            return False
    return True


# ---------------------------------------------------------------------------------------------------------------
# PointCloud2
# ---------------------------------------------------------------------------------------------------------------


@PROPERTY
@given(values=structured_arrays(), bigendian=st.booleans(), row_pad=st.integers(0, 7))
def test_cloud_to_array_reads_hand_built_clouds(values: np.ndarray, bigendian: bool, row_pad: int) -> None:
    msg = hand_cloud(values, bigendian=bigendian, row_pad=row_pad)
    got = cloud_to_array(msg)
    assert got.dtype.itemsize == values.dtype.itemsize  # padding kept: itemsize = point_step
    assert_same_fields(got, values)
    if bigendian == BIG and got.size:  # native order: a view into the message, no copy
        assert np.shares_memory(got, np.frombuffer(msg.data, np.uint8))


@PROPERTY
@given(values=structured_arrays())
def test_array_to_cloud_round_trip(values: np.ndarray) -> None:
    msg = array_to_cloud(values, "camera_link", 1_500_000_123)
    assert msg.header.frame_id == "camera_link"
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1, 500_000_123)
    assert (msg.height, msg.width) == ((1, values.shape[0]) if values.ndim == 1 else values.shape)
    assert msg.point_step == values.dtype.itemsize
    assert msg.row_step == msg.width * msg.point_step
    assert len(msg.data) == msg.row_step * msg.height
    assert [(f.name, f.offset, f.datatype, f.count) for f in msg.fields] == [
        (f.name, f.offset, f.datatype, f.count) for f in pointfields(values.dtype)
    ]
    assert msg.is_dense == all_float_fields_finite(values)
    assert_same_fields(cloud_to_array(msg), values)


@FEW
@given(values=structured_arrays(), dense=st.booleans())
def test_array_to_cloud_is_dense_override(values: np.ndarray, dense: bool) -> None:
    assert array_to_cloud(values, is_dense=dense).is_dense is dense


@PROPERTY
@given(data=st.data())
def test_array_to_cloud_accepts_big_endian_and_views(data: st.DataObject) -> None:
    native = data.draw(structured_arrays(shape=data.draw(cloud_shapes)))
    swapped = native.astype(native.dtype.newbyteorder("S"))
    msg = array_to_cloud(swapped)
    assert msg.is_bigendian == BIG
    assert_same_fields(cloud_to_array(msg), native)
    if native.ndim == 1 and native.shape[0] > 1:  # a strided (non-contiguous) input
        assert_same_fields(cloud_to_array(array_to_cloud(native[::2])), native[::2])


@pytest.mark.parametrize(
    "dtype",
    [
        np.dtype([("x", "f4"), ("y", "f4"), ("z", "f4")]),  # one float type tiling the point: the fast path
        np.dtype([("x", "f4"), ("y", "f4"), ("z", "f4"), ("rgb", "f4")]),
        np.dtype([("p", "f8", (3,)), ("q", "f8")]),
        np.dtype({"names": ["x", "y"], "formats": ["f4", "f4"], "offsets": [0, 8], "itemsize": 12}),  # a gap
        np.dtype([("x", "f4"), ("t", "f8"), ("ring", "u2")]),  # mixed types: per-field checks
    ],
)
def test_is_dense_sees_every_float_field_but_not_padding(dtype: np.dtype) -> None:
    clean = np.zeros(3, dtype)
    clean.view(np.uint8)[:] = 0xFF  # padding bytes that would read as NaN ...
    for name in dtype.names:
        clean[name] = 0  # ... while every field is finite
    assert array_to_cloud(clean).is_dense is True
    for name in dtype.names:
        if dtype.fields[name][0].base.kind != "f":
            continue
        for value in (math.nan, math.inf, -math.inf):
            dirty = clean.copy()
            column = dirty[name]
            column[np.unravel_index(column.size - 1, column.shape)] = value
            assert array_to_cloud(dirty).is_dense is False, (name, value)
            assert array_to_cloud(dirty.reshape(1, 3)).is_dense is False, (name, value)


def test_cloud_shapes_of_height_one_and_zero() -> None:
    dt = np.dtype([("x", "f4"), ("i", "u2")])
    assert cloud_to_array(array_to_cloud(np.zeros((1, 5), dt))).shape == (5,)  # height 1 is unorganised
    assert cloud_to_array(array_to_cloud(np.zeros((0, 5), dt))).shape == (0, 5)
    assert cloud_to_array(array_to_cloud(np.zeros((0,), dt))).shape == (0,)
    empty = PointCloud2()  # a default message: no fields, no points
    assert cloud_to_array(empty).size == 0


def test_endianness_does_not_change_values() -> None:
    values = np.array([(1.5, -2, 70000), (math.nan, 3, 1)], dtype=[("a", "f8"), ("b", "i2"), ("c", "u4")])
    little = cloud_to_array(hand_cloud(values, bigendian=False))
    big = cloud_to_array(hand_cloud(values, bigendian=True))
    assert_same_fields(little, big)
    assert big["c"].tolist() == [70000, 1] and big["b"].tolist() == [-2, 3]


points32 = st.floats(width=32, allow_nan=True, allow_infinity=True)


@st.composite
def point_sets(draw: st.DrawFn):
    """(points, shape) with points float32 (N, 3) or organised (H, W, 3), NaN/inf included."""
    shape = draw(st.one_of(st.tuples(st.integers(0, 30)), st.tuples(st.integers(2, 4), st.integers(0, 5))))
    return draw(hnp.arrays(np.float32, (*shape, 3), elements=points32)), shape


def bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float32).tobytes()


@PROPERTY
@given(ps=point_sets(), data=st.data())
def test_points_to_cloud_round_trip(ps: tuple[np.ndarray, tuple[int, ...]], data: st.DataObject) -> None:
    points, shape = ps
    n = math.prod(shape)
    normals = data.draw(hnp.arrays(np.float32, (n, 3), elements=points32))
    intensity = data.draw(hnp.arrays(np.float32, (n,), elements=points32))
    rgb = data.draw(hnp.arrays(np.uint8, (n, 3)))
    msg = points_to_cloud(points, "world", 2.5, normals=normals, intensity=intensity, rgb=rgb)
    names = ["x", "y", "z", "normal_x", "normal_y", "normal_z", "intensity", "rgb"]
    assert [f.name for f in msg.fields] == names
    assert all(f.datatype == 7 and f.count == 1 for f in msg.fields)
    assert [f.offset for f in msg.fields] == [4 * i for i in range(len(names))]
    assert (msg.height, msg.width) == ((1, n) if len(shape) == 1 else shape)
    assert msg.header.stamp.sec == 2 and msg.header.stamp.nanosec == 500_000_000
    finite = np.isfinite(points).all() and np.isfinite(normals).all() and np.isfinite(intensity).all()
    assert msg.is_dense == bool(finite)

    flat = points.reshape(n, 3)
    assert bits(cloud_to_points(msg, remove_nans=False)) == bits(flat)
    keep = np.isfinite(flat).all(axis=1)
    assert bits(cloud_to_points(msg)) == bits(flat[keep])
    assert bits(cloud_to_points(msg, ("intensity",), remove_nans=False)[:, 0]) == bits(intensity)
    assert np.array_equal(unpack_rgb(cloud_to_points(msg, ("rgb",), remove_nans=False)[:, 0]), rgb)

    xyz, nrm = cloud_xyz_normals(msg, remove_nans=False)
    assert bits(xyz) == bits(flat) and bits(nrm) == bits(normals)
    keep6 = keep & np.isfinite(normals).all(axis=1)
    xyz, nrm = cloud_xyz_normals(msg)
    assert bits(xyz) == bits(flat[keep6]) and bits(nrm) == bits(normals[keep6])


def test_points_to_cloud_extra_field_forms() -> None:
    pts = np.arange(12, dtype=np.float64).reshape(2, 2, 3)  # organised 2x2, float64 → cast to float32
    msg = points_to_cloud(
        pts, label=np.array([[1, 2], [3, 4]]), feat=np.ones((2, 2, 2)), rgb=np.zeros((2, 2), np.uint32)
    )
    assert [f.name for f in msg.fields] == ["x", "y", "z", "label", "feat_0", "feat_1", "rgb"]
    assert (msg.height, msg.width) == (2, 2)
    assert cloud_to_points(msg, ("label",))[:, 0].tolist() == [1.0, 2.0, 3.0, 4.0]
    assert cloud_to_points(msg).tolist() == pts.reshape(4, 3).tolist()
    # flat (N, k) extras are accepted for organised points too
    flat = points_to_cloud(pts, normals=np.tile([0.0, 0.0, 1.0], (4, 1)))
    assert cloud_xyz_normals(flat)[1].tolist() == [[0.0, 0.0, 1.0]] * 4


def test_cloud_to_points_reads_other_datatypes_and_counts() -> None:
    values = np.zeros(3, dtype=[("x", "f8"), ("pad", "u1"), ("y", "i2"), ("z", "u4"), ("h", "f4", (2,))])
    values["x"], values["y"], values["z"] = [0.5, 1.0, 2.0], [-1, 2, 3], [7, 8, 9]
    values["h"] = [[1, 2], [3, 4], [math.nan, 6]]
    msg = hand_cloud(values, bigendian=True, row_pad=3)
    assert cloud_to_points(msg).tolist() == [[0.5, -1.0, 7.0], [1.0, 2.0, 8.0], [2.0, 3.0, 9.0]]
    assert cloud_to_points(msg, ("h", "x")).tolist() == [[1.0, 2.0, 0.5], [3.0, 4.0, 1.0]]
    assert cloud_to_points(msg, "z").tolist() == [[7.0], [8.0], [9.0]]


@PROPERTY
@given(rgb=hnp.arrays(np.uint8, st.tuples(st.integers(0, 20), st.just(3))))
def test_pack_unpack_rgb(rgb: np.ndarray) -> None:
    packed = pack_rgb(rgb)
    assert packed.dtype == np.float32 and packed.shape == rgb.shape[:1]
    assert np.isfinite(packed).all()  # PCL-packed colours never make a cloud non-dense
    expected = [(int(r) << 16) | (int(g) << 8) | int(b) for r, g, b in rgb.tolist()]
    assert packed.view(np.uint32).tolist() == expected
    assert np.array_equal(unpack_rgb(packed), rgb)
    assert np.array_equal(unpack_rgb(packed.view(np.uint32)), rgb)


def test_pack_rgb_known_value_and_errors() -> None:
    assert pack_rgb(np.array([[255, 128, 1]], np.uint8)).view(np.uint32)[0] == 0x00FF8001
    assert pack_rgb(np.array([255, 0, 0])).view(np.uint32) == 0x00FF0000  # int colours 0..255 are fine
    with pytest.raises(ValueError, match="uint8"):
        pack_rgb(np.array([[0.5, 0.5, 0.5]]))
    with pytest.raises(ValueError, match="uint8"):
        pack_rgb(np.array([[256, 0, 0]]))
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        pack_rgb(np.zeros((2, 4), np.uint8))
    with pytest.raises(ValueError, match="float32"):
        unpack_rgb(np.zeros(3, np.float64))


def _valid_cloud() -> PointCloud2:
    return hand_cloud(np.zeros(4, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")]), bigendian=False)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda m: setattr(m, "data", m.data[:-1]), r"data has 47 bytes, expected row_step \* height"),
        (lambda m: setattr(m, "row_step", 52), r"data has 48 bytes, expected row_step \* height = 52 \* 1"),
        (lambda m: setattr(m, "row_step", 44), r"row_step 44 is smaller than width \* point_step"),
        (lambda m: setattr(m, "point_step", 10), r"point_step 10 is too small: field 'z' \(FLOAT32 x1 at offset 8\)"),
        (lambda m: setattr(m.fields[1], "datatype", 9), r"field 'y' has unknown datatype 9"),
        (lambda m: setattr(m.fields[1], "datatype", 0), r"unknown datatype 0"),
        (lambda m: setattr(m.fields[2], "name", ""), r"empty name"),
        (lambda m: setattr(m.fields[2], "name", "x"), r"'x' more than once"),
        (lambda m: setattr(m.fields[0], "count", 0), r"count 0"),
        (lambda m: setattr(m.fields[2], "count", 2), r"point_step 12 is too small: field 'z' \(FLOAT32 x2"),
        (lambda m: setattr(m, "point_step", 0), r"point_step"),
    ],
)
def test_cloud_to_array_rejects_inconsistent_messages(change, message: str) -> None:
    msg = _valid_cloud()
    change(msg)
    with pytest.raises(ValueError, match=message):
        cloud_to_array(msg)


def test_array_to_cloud_and_points_errors() -> None:
    with pytest.raises(ValueError, match="structured"):
        array_to_cloud(np.zeros((4, 3), np.float32))
    with pytest.raises(ValueError, match=r"shape \(N,\) or \(H, W\)"):
        array_to_cloud(np.zeros((2, 2, 2), [("x", "f4")]))
    for bad in ("i8", "u8", "?", "c8", "f2"):
        with pytest.raises(ValueError, match="PointField cannot hold"):
            array_to_cloud(np.zeros(2, [("x", "f4"), ("v", bad)]))
    with pytest.raises(ValueError, match="1-D subarray"):
        array_to_cloud(np.zeros(2, [("m", "f4", (2, 2))]))
    with pytest.raises(ValueError, match="1-D subarray"):
        array_to_cloud(np.zeros(2, [("s", [("a", "f4")])]))
    with pytest.raises(ValueError, match=r"\(N, 3\) or \(H, W, 3\)"):
        points_to_cloud(np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"intensity= has shape \(3,\)"):
        points_to_cloud(np.zeros((4, 3)), intensity=np.zeros(3))
    with pytest.raises(ValueError, match="'x' given twice"):
        points_to_cloud(np.zeros((4, 3)), x=np.zeros(4))
    with pytest.raises(ValueError, match="normals= needs 3 columns"):
        points_to_cloud(np.zeros((4, 3)), normals=np.zeros((4, 2)))
    msg = points_to_cloud(np.zeros((4, 3)), intensity=np.zeros(4))
    with pytest.raises(ValueError, match=r"lacks field\(s\) rgb; it has: x, y, z, intensity"):
        cloud_to_points(msg, ("x", "rgb"))
    with pytest.raises(ValueError, match="missing: normal_x, normal_y, normal_z"):
        cloud_xyz_normals(msg)
    with pytest.raises(ValueError, match="at least one field"):
        cloud_to_points(msg, ())


def test_cloud_speed_640x480_xyzrgb() -> None:
    """The 4.9 MB camera cloud must convert in milliseconds (the slow rclpy data paths take 160-300 ms)."""
    rng = np.random.default_rng(1)
    points = rng.random((480, 640, 3), dtype=np.float32)
    rgb = pack_rgb(rng.integers(0, 256, (480, 640, 3), dtype=np.uint8))
    best = math.inf
    for _ in range(3):
        start = time.perf_counter()
        back = cloud_to_points(points_to_cloud(points, "camera", None, rgb=rgb), ("x", "y", "z", "rgb"))
        best = min(best, time.perf_counter() - start)
    assert back.shape == (640 * 480, 4)
    assert best < 0.1, f"640x480 xyzrgb cloud round trip took {best * 1e3:.1f} ms"


# ---------------------------------------------------------------------------------------------------------------
# Image
# ---------------------------------------------------------------------------------------------------------------


@st.composite
def images(draw: st.DrawFn):
    """(encoding, native pixel array) with random size and random bits (NaN payloads for 32FC1)."""
    encoding = draw(st.sampled_from(sorted(IMAGE_ENCODINGS)))
    dtype, channels = IMAGE_ENCODINGS[encoding]
    h, w = draw(st.integers(0, 6)), draw(st.integers(0, 7))
    shape = (h, w) if channels == 1 else (h, w, channels)
    n = math.prod(shape)
    raw = draw(st.binary(min_size=n * dtype.itemsize, max_size=n * dtype.itemsize))
    return encoding, np.frombuffer(raw, dtype=dtype, count=n).reshape(shape).copy()


def hand_image(encoding: str, pixels: np.ndarray, *, bigendian: bool, row_pad: int) -> Image:
    wire = pixels.astype(pixels.dtype.newbyteorder(">" if bigendian else "<"))
    h, w = pixels.shape[:2]
    row_bytes = pixels[0].nbytes if h else w * pixels.itemsize * (pixels.shape[2] if pixels.ndim == 3 else 1)
    data = b"".join(wire[i].tobytes() + b"\xab" * row_pad for i in range(h))
    return Image(height=h, width=w, encoding=encoding, is_bigendian=int(bigendian), step=row_bytes + row_pad, data=data)


@PROPERTY
@given(img=images(), bigendian=st.booleans(), row_pad=st.integers(0, 7))
def test_image_to_array_reads_hand_built_images(img: tuple[str, np.ndarray], bigendian: bool, row_pad: int) -> None:
    encoding, pixels = img
    msg = hand_image(encoding, pixels, bigendian=bigendian, row_pad=row_pad)
    got = image_to_array(msg)
    assert got.shape == pixels.shape and got.dtype == pixels.dtype and got.dtype.isnative
    assert np.ascontiguousarray(got).tobytes() == pixels.tobytes()
    if (bigendian == BIG or pixels.itemsize == 1) and got.size:
        assert np.shares_memory(got, np.frombuffer(msg.data, np.uint8))


@PROPERTY
@given(img=images(), swapped=st.booleans())
def test_array_to_image_round_trip(img: tuple[str, np.ndarray], swapped: bool) -> None:
    encoding, pixels = img
    source = pixels.astype(pixels.dtype.newbyteorder("S")) if swapped else pixels
    msg = array_to_image(source, encoding, "camera_optical", Time(sec=3, nanosec=4))
    assert (msg.height, msg.width, msg.encoding) == (*pixels.shape[:2], encoding)
    assert msg.step == pixels.shape[1] * pixels.itemsize * (pixels.shape[2] if pixels.ndim == 3 else 1)
    assert msg.is_bigendian == int(BIG)
    assert (msg.header.frame_id, msg.header.stamp.sec, msg.header.stamp.nanosec) == ("camera_optical", 3, 4)
    assert image_to_array(msg).tobytes() == pixels.tobytes()
    if pixels.ndim == 2:  # single channel given as (H, W, 1)
        assert image_to_array(array_to_image(pixels[:, :, None], encoding)).tobytes() == pixels.tobytes()


def test_image_errors() -> None:
    with pytest.raises(ValueError, match=r"unsupported image encoding 'yuv422'; supported: rgb8, bgr8, .*32FC1"):
        image_to_array(Image(encoding="yuv422", height=1, width=1, step=2, data=b"\0\0"))
    with pytest.raises(ValueError, match="unsupported image encoding 'bayer_rggb8'"):
        array_to_image(np.zeros((2, 2), np.uint8), "bayer_rggb8")
    with pytest.raises(ValueError, match=r"step 5 is smaller than width \* channels \* bytes = 6"):
        image_to_array(Image(encoding="rgb8", height=1, width=2, step=5, data=b"\0" * 5))
    with pytest.raises(ValueError, match=r"data has 7 bytes, expected step \* height = 4 \* 2"):
        image_to_array(Image(encoding="mono16", height=2, width=2, step=4, data=b"\0" * 7))
    with pytest.raises(ValueError, match="'16UC1' needs uint16 pixels, got int16"):
        array_to_image(np.zeros((2, 2), np.int16), "16UC1")
    with pytest.raises(ValueError, match="'32FC1' needs float32 pixels, got float64"):
        array_to_image(np.zeros((2, 2)), "32FC1")
    with pytest.raises(ValueError, match=r"'rgb8' needs shape \(H, W, 3\), got \(2, 2, 4\)"):
        array_to_image(np.zeros((2, 2, 4), np.uint8), "rgb8")
    with pytest.raises(ValueError, match=r"'mono8' needs shape \(H, W\), got \(2, 2, 3\)"):
        array_to_image(np.zeros((2, 2, 3), np.uint8), "mono8")


def test_image_speed_640x480() -> None:
    rng = np.random.default_rng(2)
    for encoding, pixels in (
        ("rgb8", rng.integers(0, 256, (480, 640, 3), dtype=np.uint8)),
        ("16UC1", rng.integers(0, 5000, (480, 640), dtype=np.uint16)),
    ):
        best = math.inf
        for _ in range(3):
            start = time.perf_counter()
            back = image_to_array(array_to_image(pixels, encoding))
            best = min(best, time.perf_counter() - start)
        assert np.array_equal(back, pixels)
        assert best < 0.05, f"640x480 {encoding} round trip took {best * 1e3:.1f} ms"


@PROPERTY
@given(
    depth=hnp.arrays(np.uint16, st.tuples(st.integers(0, 5), st.integers(0, 6))),
    encoding=st.sampled_from(["16UC1", "mono16"]),
)
def test_depth_millimetres(depth: np.ndarray, encoding: str) -> None:
    msg = array_to_image(depth, encoding)
    for got in (depth_to_meters(msg), depth_to_meters(depth), depth_to_meters(depth, encoding)):
        assert got.dtype == np.float32 and got.shape == depth.shape
        assert np.isnan(got[depth == 0]).all()
        valid = depth != 0
        assert got[valid].tolist() == [np.float32(float(v) / 1000.0) for v in depth[valid].tolist()]
    got = depth_to_meters(msg)
    got[...] = 1.0  # a new array: writing it must not touch the message
    assert np.array_equal(image_to_array(msg), depth)


@PROPERTY
@given(depth=hnp.arrays(np.float32, st.tuples(st.integers(0, 5), st.integers(0, 6)), elements=points32))
def test_depth_metres(depth: np.ndarray) -> None:
    msg = array_to_image(depth, "32FC1")
    expected = [v if math.isfinite(v) and v > 0 else math.nan for v in depth.reshape(-1).tolist()]
    for got in (depth_to_meters(msg), depth_to_meters(depth), depth_to_meters(depth[:, :, None])):
        assert got.dtype == np.float32 and got.shape == depth.shape
        assert np.array_equal(got.reshape(-1), np.array(expected, np.float32), equal_nan=True)
    depth_to_meters(msg)[...] = 0.0
    assert image_to_array(msg).tobytes() == depth.tobytes()


def test_depth_errors() -> None:
    with pytest.raises(ValueError, match="unsupported depth encoding 'rgb8'"):
        depth_to_meters(array_to_image(np.zeros((2, 2, 3), np.uint8), "rgb8"))
    with pytest.raises(ValueError, match="cannot tell the unit of a int32 array"):
        depth_to_meters(np.zeros((2, 2), np.int32))
    with pytest.raises(ValueError, match="16UC1 depth must be uint16"):
        depth_to_meters(np.zeros((2, 2), np.float32), "16UC1")
    with pytest.raises(ValueError, match="'32FC1' given for a '16UC1' image"):
        depth_to_meters(array_to_image(np.zeros((2, 2), np.uint16), "16UC1"), "32FC1")
    with pytest.raises(ValueError, match=r"single-channel \(H, W\)"):
        depth_to_meters(np.zeros((2, 2, 2), np.uint16))


# ---------------------------------------------------------------------------------------------------------------
# CameraInfo
# ---------------------------------------------------------------------------------------------------------------

finite = st.floats(-1e4, 1e4, allow_nan=False)


@st.composite
def intrinsics(draw: st.DrawFn) -> Intrinsics:
    w, h = draw(st.integers(1, 4096)), draw(st.integers(1, 4096))
    fx, fy = draw(st.floats(1.0, 1e4)), draw(st.floats(1.0, 1e4))
    k = np.array([[fx, draw(finite), draw(finite)], [0.0, fy, draw(finite)], [0.0, 0.0, 1.0]])
    d = draw(st.lists(st.floats(-1, 1), max_size=8))
    r = quaternion_to_matrix(draw(unit_quaternions))
    p = np.array(draw(st.lists(finite, min_size=12, max_size=12))).reshape(3, 4)
    p[2] = (0.0, 0.0, 1.0, 0.0)  # as in every real P (an all-zero P reads back as [K | 0], tested below)
    model = draw(st.sampled_from(["plumb_bob", "rational_polynomial", "equidistant"]))
    return Intrinsics(w, h, k, np.array(d), model, r, p, frame_id=draw(field_names))




@FEW
@given(intr=intrinsics(), stamp=st.integers(0, 2**40))
def test_camera_info_round_trip(intr: Intrinsics, stamp: int) -> None:
    msg = intrinsics_to_camera_info(intr, stamp)
    assert stamp_to_ns(msg.header.stamp) == stamp and msg.header.frame_id == intr.frame_id
    assert list(msg.k) == intr.k.reshape(-1).tolist() and list(msg.d) == intr.d.tolist()
    back = camera_info_to_intrinsics(msg)
    assert back == intr and hash(back) == hash(intr)
    assert (back.fx, back.fy, back.cx, back.cy) == (intr.k[0, 0], intr.k[1, 1], intr.k[0, 2], intr.k[1, 2])
    msg.k[0] = 1.0  # the message holds its own arrays
    assert back.k[0, 0] == intr.k[0, 0]


def test_intrinsics_defaults_fov_and_immutability() -> None:
    intr = Intrinsics.from_fov(640, 480, math.radians(60.0), frame_id="cam")
    f = 240.0 / math.tan(math.radians(30.0))
    assert (intr.fx, intr.fy, intr.cx, intr.cy) == (pytest.approx(f), pytest.approx(f), 319.5, 239.5)
    # the top edge of the field of view projects onto the top pixel edge, v = -0.5
    assert intr.fy * math.tan(-math.radians(30.0)) + intr.cy == pytest.approx(-0.5)
    assert np.array_equal(intr.r, np.eye(3)) and np.array_equal(intr.p[:, :3], intr.k) and not intr.p[:, 3].any()
    assert intr.d.tolist() == [0.0] * 5 and intr.distortion_model == "plumb_bob"
    with pytest.raises(ValueError, match="read-only"):
        intr.k[0, 0] = 1.0
    with pytest.raises(AttributeError):
        intr.width = 10  # type: ignore[misc]
    assert intr != Intrinsics.from_fov(640, 480, math.radians(61.0), frame_id="cam")
    # an all-zero R and P (unset by some drivers) read back as identity and [K | 0]
    msg = intrinsics_to_camera_info(intr)
    msg.r[:] = 0.0
    msg.p[:] = 0.0
    assert camera_info_to_intrinsics(msg) == intr


def test_intrinsics_errors() -> None:
    with pytest.raises(ValueError, match="all-zero K"):
        camera_info_to_intrinsics(CameraInfo(width=640, height=480))
    msg = intrinsics_to_camera_info(Intrinsics.from_fov(64, 48, 1.0))
    msg.width = 0
    with pytest.raises(ValueError, match="image size 0x48"):
        camera_info_to_intrinsics(msg)
    with pytest.raises(ValueError, match="fov_y_rad"):
        Intrinsics.from_fov(64, 48, math.pi)
    with pytest.raises(ValueError, match="focal lengths"):
        Intrinsics(64, 48, np.diag([0.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match=r"k needs shape \(3, 3\)"):
        Intrinsics(64, 48, np.eye(2))


# ---------------------------------------------------------------------------------------------------------------
# Geometry
# ---------------------------------------------------------------------------------------------------------------




@PROPERTY
@given(q=unit_quaternions, t=translations, scale=st.floats(0.01, 100))
def test_pose_and_transform_round_trip(q: np.ndarray, t: np.ndarray, scale: float) -> None:
    big_t = np.eye(4)
    big_t[:3, :3] = quaternion_to_matrix(q)
    big_t[:3, 3] = t
    pose = matrix_to_pose(big_t)
    pq = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w])
    assert pq[3] >= 0.0 and same_rotation(pq, q)
    assert np.allclose(pose_to_matrix(pose), big_t, atol=1e-9, rtol=0)
    assert np.allclose(pose_to_matrix(PoseStamped(pose=pose)), big_t, atol=1e-9, rtol=0)
    tf = matrix_to_transform(big_t[:3])  # (3, 4) is accepted too
    assert np.allclose(transform_to_matrix(tf), big_t, atol=1e-9, rtol=0)
    assert np.allclose(transform_to_matrix(TransformStamped(transform=tf)), big_t, atol=1e-9, rtol=0)
    # non-unit quaternions in messages are normalised
    scaled = Pose(
        position=pose.position,
        orientation=Quaternion(x=pq[0] * scale, y=pq[1] * scale, z=pq[2] * scale, w=pq[3] * scale),
    )
    assert np.allclose(pose_to_matrix(scaled), big_t, atol=1e-9, rtol=0)


@FEW
@given(q=unit_quaternions, noise=hnp.arrays(np.float64, (3, 3), elements=st.floats(-1e-4, 1e-4)))
def test_matrix_to_pose_reorthonormalises(q: np.ndarray, noise: np.ndarray) -> None:
    m = quaternion_to_matrix(q) + noise
    # the nearest rotation is the polar factor M (MᵀM)^(-1/2), computed here by eigendecomposition
    evals, evecs = np.linalg.eigh(m.T @ m)
    nearest = m @ evecs @ np.diag(evals**-0.5) @ evecs.T
    t = np.eye(4)
    t[:3, :3] = m
    pose = matrix_to_pose(t)
    pq = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w])
    assert np.linalg.norm(pq) == pytest.approx(1.0, abs=1e-12)
    assert np.allclose(pose_to_matrix(pose)[:3, :3], nearest, atol=1e-9, rtol=0)
    assert np.allclose(transform_to_matrix(matrix_to_transform(t))[:3, :3], nearest, atol=1e-9, rtol=0)


def test_geometry_errors() -> None:
    for bad in (Quaternion(x=0.0, y=0.0, z=0.0, w=0.0), Quaternion(x=math.nan, y=0.0, z=0.0, w=1.0)):
        with pytest.raises(ValueError, match="quaternion is zero or not finite"):
            pose_to_matrix(Pose(orientation=bad))
        with pytest.raises(ValueError, match="quaternion is zero or not finite"):
            transform_to_matrix(Transform(rotation=bad))
    with pytest.raises(ValueError, match="not a rotation"):
        matrix_to_pose(np.diag([2.0, 2.0, 2.0, 1.0]))
    with pytest.raises(ValueError, match="not a rotation"):
        matrix_to_transform(np.diag([1.0, 1.0, -1.0, 1.0]))  # a reflection
    with pytest.raises(ValueError, match="bottom row"):
        matrix_to_pose(np.ones((4, 4)))
    with pytest.raises(ValueError, match=r"\(4, 4\) or \(3, 4\)"):
        matrix_to_pose(np.eye(3))
    with pytest.raises(ValueError, match="translation is not finite"):
        matrix_to_pose(np.array([[1, 0, 0, math.inf], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]], float))


@PROPERTY
@given(
    qs=st.lists(unit_quaternions, max_size=8),
    data=st.data(),
)
def test_pose_array_round_trip(qs: list[np.ndarray], data: st.DataObject) -> None:
    rows = np.array([[*data.draw(translations), *q] for q in qs]).reshape(-1, 7)
    msg = array_to_pose_array(rows, "map", 7)
    assert msg.header.frame_id == "map" and stamp_to_ns(msg.header.stamp) == 7 and len(msg.poses) == len(qs)
    back = pose_array_to_array(msg)
    assert back.shape == (len(qs), 7) and back.dtype == np.float64
    assert np.allclose(back, rows, atol=1e-12, rtol=0)
    for row, pose in zip(rows, msg.poses):
        assert np.allclose(pose_to_matrix(pose)[:3, 3], row[:3])


def test_pose_array_normalises_and_rejects() -> None:
    back = pose_array_to_array(array_to_pose_array([[1, 2, 3, 0, 0, 0, 2.0]]))
    assert back.tolist() == [[1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0]]
    with pytest.raises(ValueError, match=r"row 1 has a zero or non-finite quaternion"):
        array_to_pose_array([[0, 0, 0, 0, 0, 0, 1], [0, 0, 0, 0, 0, 0, 0]])
    with pytest.raises(ValueError, match=r"shape \(N, 7\)"):
        array_to_pose_array(np.zeros((2, 6)))
    assert pose_array_to_array(PoseArray()).shape == (0, 7)


# ---------------------------------------------------------------------------------------------------------------
# Time
# ---------------------------------------------------------------------------------------------------------------

stamp_ns = st.integers(-(2**31) * 10**9, 2**31 * 10**9 - 1)


@PROPERTY
@given(ns=stamp_ns)
def test_stamp_ns_round_trip(ns: int) -> None:
    t = ns_to_stamp(ns)
    assert 0 <= t.nanosec < 10**9
    assert stamp_to_ns(t) == ns
    assert stamp_to_ns(to_stamp(ns)) == ns and stamp_to_ns(to_stamp(np.int64(ns))) == ns
    assert stamp_to_ns(to_stamp(t)) == ns
    assert stamp_to_sec(t) == pytest.approx(ns / 1e9, rel=1e-15, abs=1e-9)


@PROPERTY
@given(seconds=st.floats(-2.0e9, 2.1e9))
def test_float_seconds_round_to_nearest_ns(seconds: float) -> None:
    t = to_stamp(seconds)
    assert 0 <= t.nanosec < 10**9
    exact = Fraction(seconds) * 10**9  # the float's exact value in ns
    assert abs(stamp_to_ns(t) - exact) <= Fraction(1, 2) + Fraction(1, 10**6)
    assert stamp_to_ns(to_stamp(np.float64(seconds))) == stamp_to_ns(t)


def test_stamp_forms_and_errors() -> None:
    assert stamp_to_ns(to_stamp(None)) == 0
    original = Time(sec=5, nanosec=6)
    copy = to_stamp(original)
    assert copy == original and copy is not original
    assert stamp_to_ns(to_stamp(-0.5)) == -500_000_000 and to_stamp(-0.5).sec == -1

    class RclpyLikeTime:  # rclpy.time.Time's interface, without importing rclpy
        nanoseconds = 1_234_567_890_123

    assert stamp_to_ns(to_stamp(RclpyLikeTime())) == 1_234_567_890_123
    assert stamp_to_ns(RclpyLikeTime()) == 1_234_567_890_123
    assert to_stamp(0.9999999999).sec == 1 and to_stamp(0.9999999999).nanosec == 0  # carry into seconds
    with pytest.raises(TypeError, match="bool"):
        to_stamp(True)
    with pytest.raises(TypeError, match="cannot make a stamp from str"):
        to_stamp("now")
    with pytest.raises(ValueError, match="non-finite"):
        to_stamp(math.nan)
    with pytest.raises(ValueError, match="int32 seconds range"):
        ns_to_stamp(2**31 * 10**9)
    with pytest.raises(ValueError, match="int32 seconds range"):
        to_stamp(3.0e9)
    with pytest.raises(TypeError):
        stamp_to_ns(1.0)


# ---------------------------------------------------------------------------------------------------------------
# Wire format
# ---------------------------------------------------------------------------------------------------------------


def test_messages_serialise_and_deserialise() -> None:
    from rclpy.serialization import deserialize_message, serialize_message

    def wire(msg):
        return deserialize_message(serialize_message(msg), type(msg))

    rng = np.random.default_rng(3)
    values = np.zeros(
        (3, 4), dtype={"names": ["a", "b"], "formats": ["f8", ("i2", (3,))], "offsets": [2, 12], "itemsize": 20}
    )
    values["a"] = rng.standard_normal((3, 4))
    values["a"][0, 0] = math.nan
    values["b"] = rng.integers(-100, 100, (3, 4, 3))
    msg = wire(array_to_cloud(values, "base", 12.25))
    assert_same_fields(cloud_to_array(msg), values)
    assert msg.is_dense is False and stamp_to_sec(msg.header.stamp) == 12.25

    points = rng.standard_normal((10, 3)).astype(np.float32)
    normals = rng.standard_normal((10, 3)).astype(np.float32)
    xyz, nrm = cloud_xyz_normals(wire(points_to_cloud(points, normals=normals, rgb=np.zeros((10, 3), np.uint8))))
    assert np.array_equal(xyz, points) and np.array_equal(nrm, normals)

    for encoding in IMAGE_ENCODINGS:
        dtype, channels = IMAGE_ENCODINGS[encoding]
        shape = (5, 7) if channels == 1 else (5, 7, channels)
        pixels = rng.integers(0, 200, shape).astype(dtype)
        assert np.array_equal(image_to_array(wire(array_to_image(pixels, encoding, "cam"))), pixels)

    intr = Intrinsics.from_fov(640, 480, 1.0, frame_id="cam")
    assert camera_info_to_intrinsics(wire(intrinsics_to_camera_info(intr, 3))) == intr

    rows = np.array([[1.0, 2.0, 3.0, 0.0, 0.0, math.sqrt(0.5), math.sqrt(0.5)]])
    assert np.array_equal(pose_array_to_array(wire(array_to_pose_array(rows, "map"))), rows)
    t = np.eye(4)
    t[:3, 3] = (0.1, 0.2, 0.3)
    assert np.array_equal(pose_to_matrix(wire(matrix_to_pose(t))), t)
    assert np.array_equal(transform_to_matrix(wire(matrix_to_transform(t))), t)
    assert isinstance(wire(Point()), Point) and isinstance(wire(Vector3()), Vector3)


STRICT_SCRIPT = """
import sys
import numpy as np
import contact_common.conversions as c
assert "rclpy" not in sys.modules, "importing conversions must not import rclpy"
pts = np.random.default_rng(0).random((50, 3), dtype=np.float32)
msg = c.points_to_cloud(pts, "cam", 1.5, normals=pts, intensity=pts[:, 0], rgb=np.zeros((50, 3), np.uint8))
assert np.array_equal(c.cloud_to_points(msg), pts)
s = np.zeros(4, dtype=[("a", "f8"), ("b", "u2", (2,))])
assert c.cloud_to_array(c.array_to_cloud(s.astype(s.dtype.newbyteorder("S")), "x", np.int64(5))).shape == (4,)
img = np.zeros((4, 5, 3), np.uint8)
assert c.image_to_array(c.array_to_image(img, "rgb8", "cam", 2)).shape == (4, 5, 3)
c.depth_to_meters(c.array_to_image(np.ones((4, 5), np.uint16), "16UC1"))
intr = c.Intrinsics.from_fov(64, 48, 1.0, "cam")
assert c.camera_info_to_intrinsics(c.intrinsics_to_camera_info(intr, np.int64(3))) == intr
c.pose_to_matrix(c.matrix_to_pose(np.eye(4)))
c.transform_to_matrix(c.matrix_to_transform(np.eye(4)))
c.pose_array_to_array(c.array_to_pose_array(np.array([[0, 0, 0, 0, 0, 0, 1.0]], np.float32), "map", np.float64(1.0)))
print("ok")
"""


def test_messages_pass_rclpy_strict_field_checks() -> None:
    """With ROS_PYTHON_CHECK_FIELDS=1 rclpy asserts every field's Python type: no numpy scalars may leak in."""
    env = dict(os.environ, ROS_PYTHON_CHECK_FIELDS="1")
    proc = subprocess.run([sys.executable, "-c", STRICT_SCRIPT], env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "ok"
