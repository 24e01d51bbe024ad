"""The one PCD reader (io/pcd.py): every DATA variant written and read back, files Open3D writes read as Open3D reads
them (map fields through mapping/cloud_io.py), hand-built LZF streams, and a one-line InputError per bad file."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sgmos_tools.errors import InputError
from sgmos_tools.io.lzf import lzf_decompress
from sgmos_tools.io.pcd import read_pcd, read_viewpoint, write_pcd
from sgmos_tools.mapping.cloud_io import read_cloud, read_fields, write_cloud

HEAD = "VERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 2\nHEIGHT 1\n"


def _columns(n: int, seed: int = 0) -> dict[str, np.ndarray]:
    """One column of every type a PCD field can have, with values that use the type's whole range."""
    rng = np.random.default_rng(seed)
    cols: dict[str, np.ndarray] = {
        "x": rng.normal(size=n).astype(np.float32) * 1e3,
        "y": rng.normal(size=n).astype(np.float32),
        "z": rng.normal(size=n).astype(np.float32) * 1e-3,
        "intensity": rng.random(n).astype(np.float32),
        "t": rng.normal(size=n) * 1e9,
    }
    for code in ("u1", "i1", "u2", "i2", "u4", "i4", "u8", "i8"):
        info = np.iinfo(np.dtype(code))
        cols[code] = rng.integers(info.min, info.max, size=n, dtype=np.dtype(code), endpoint=True)
    return cols


def _pose() -> np.ndarray:
    a = 0.7
    T = np.eye(4)
    T[:3, :3] = [[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]]
    T[:3, 3] = [12.5, -3.25, 1.75]
    return T


@pytest.mark.parametrize("data", ["binary", "ascii"])
def test_every_field_type_round_trips(tmp_path: Path, data: str) -> None:
    cols = _columns(300)
    path = tmp_path / f"{data}.pcd"
    write_pcd(path, cols, _pose(), data=data)
    assert f"\nDATA {data}\n".encode() in path.read_bytes()[:600]
    pcd = read_pcd(path)
    assert list(pcd.fields) == list(cols)
    for name, col in cols.items():
        assert pcd.fields[name].dtype == col.dtype, name
        np.testing.assert_array_equal(pcd.fields[name], col, err_msg=name)
    np.testing.assert_allclose(pcd.viewpoint, _pose(), atol=1e-12)
    np.testing.assert_allclose(read_viewpoint(path), _pose(), atol=1e-12)
    np.testing.assert_array_equal(pcd.xyz, np.column_stack([cols["x"], cols["y"], cols["z"]]).astype(np.float64))


@pytest.mark.parametrize("data", ["binary", "ascii"])
def test_an_empty_cloud_round_trips(tmp_path: Path, data: str) -> None:
    empty = np.zeros(0, dtype=np.float32)
    write_pcd(tmp_path / "e.pcd", {"x": empty, "y": empty, "z": empty}, data=data)
    pcd = read_pcd(tmp_path / "e.pcd")
    assert pcd.xyz.shape == (0, 3) and pcd.colors is None


def _open3d_cloud(n: int):
    import open3d as o3d

    rng = np.random.default_rng(7)
    pc = o3d.t.geometry.PointCloud()
    pc.point.positions = o3d.core.Tensor.from_numpy(rng.normal(size=(n, 3)).astype(np.float32) * 50)
    pc.point.intensity = o3d.core.Tensor.from_numpy(rng.random((n, 1)).astype(np.float32))
    pc.point.colors = o3d.core.Tensor.from_numpy(rng.integers(0, 256, size=(n, 3), dtype=np.uint8))
    pc.point.scans_seen = o3d.core.Tensor.from_numpy(rng.integers(-5, 1 << 20, size=(n, 1), dtype=np.int32))
    pc.point.stamp = o3d.core.Tensor.from_numpy(rng.normal(size=(n, 1)) * 1e6)
    return pc


@pytest.mark.parametrize("ascii, compressed", [(True, False), (False, False), (False, True)])
def test_files_open3d_writes_read_as_open3d_reads_them(tmp_path: Path, ascii: bool, compressed: bool) -> None:
    import open3d as o3d

    path = tmp_path / "o3d.pcd"
    assert o3d.t.io.write_point_cloud(path, _open3d_cloud(2000), write_ascii=ascii, compressed=compressed)
    kind = "ascii" if ascii else "binary_compressed" if compressed else "binary"
    assert f"\nDATA {kind}\n".encode() in path.read_bytes()[:600]
    want = o3d.t.io.read_point_cloud(path)
    got = read_fields(path)
    assert set(got) == set(want.point)
    for name in want.point:
        ref = want.point[name].numpy()
        ref = ref.reshape(-1) if ref.shape[1] == 1 else ref
        assert got[name].dtype == ref.dtype, name
        np.testing.assert_array_equal(got[name], ref, err_msg=name)
    xyz, inten = read_cloud(path)
    np.testing.assert_array_equal(xyz, want.point.positions.numpy().astype(np.float64))
    np.testing.assert_array_equal(inten, want.point.intensity.numpy().reshape(-1).astype(np.float64))


@pytest.mark.parametrize("suffix", [".pcd", ".ply"])
def test_build_map_files_read_back(tmp_path: Path, suffix: str) -> None:
    rng = np.random.default_rng(2)
    xyz, inten = rng.normal(size=(500, 3)) * 20, rng.random(500)
    colors = rng.integers(0, 256, size=(500, 3), dtype=np.uint8)
    seen = rng.integers(1, 9, size=500, dtype=np.int32)
    write_cloud(tmp_path / f"m{suffix}", xyz, inten, extra={"scans_seen": seen}, colors=colors)
    got_xyz, got_int = read_cloud(tmp_path / f"m{suffix}")
    np.testing.assert_array_equal(got_xyz, xyz.astype(np.float32).astype(np.float64))
    np.testing.assert_array_equal(got_int, inten.astype(np.float32).astype(np.float64))
    f = read_fields(tmp_path / f"m{suffix}")
    np.testing.assert_array_equal(f["colors"], colors)
    np.testing.assert_array_equal(f["scans_seen"], seen)


def test_an_empty_pcd_map_is_the_header_it_always_was(tmp_path: Path) -> None:
    write_cloud(tmp_path / "e.pcd", np.zeros((0, 3)), np.zeros(0))
    assert (tmp_path / "e.pcd").read_text() == (
        "# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\n"
        "TYPE F F F F\nCOUNT 1 1 1 1\nWIDTH 0\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA binary\n"
    )
    xyz, inten = read_cloud(tmp_path / "e.pcd")
    assert xyz.shape == (0, 3) and inten is not None and inten.shape == (0,)
    assert read_fields(tmp_path / "e.pcd")["positions"].shape == (0, 3)


def test_nan_positions_in_a_pcd_map_are_refused_by_name(tmp_path: Path) -> None:
    nan = np.array([0.0, np.nan], dtype=np.float32)
    write_pcd(tmp_path / "nan.pcd", {"x": nan, "y": nan, "z": nan, "intensity": nan})
    with pytest.raises(InputError, match=r"nan\.pcd: map positions must be finite"):
        read_cloud(tmp_path / "nan.pcd")


def test_lzf_literals_and_overlapping_back_references() -> None:
    # literal 01, then 3 bytes from 1 back (overlapping: 01 01 01); literal 02 + the same; a 4-byte literal
    stream = bytes([0x00, 0x01, 0x20, 0x00, 0x00, 0x02, 0x20, 0x00, 0x03, 3, 4, 5, 6])
    assert lzf_decompress(stream, 12).tolist() == [1, 1, 1, 1, 2, 2, 2, 2, 3, 4, 5, 6]
    # a long reference: 7 in the top bits, then 10 more: 7 + 10 + 2 = 19 bytes from 2 back
    stream = bytes([0x01, 0xAA, 0xBB, 0xE0, 10, 0x01])
    assert lzf_decompress(stream, 21).tolist() == [0xAA, 0xBB] * 10 + [0xAA]
    for bad, size in [(bytes([0x20, 0x05]), 3), (bytes([0x03, 1, 2]), 4), (bytes([0x00, 1]), 2)]:
        with pytest.raises(ValueError):
            lzf_decompress(bad, size)


def _compressed(columns: bytes, n: int, fields: str = "FIELDS x y z\nSIZE 1 1 1\nTYPE U U U\nCOUNT 1 1 1\n") -> bytes:
    """A binary_compressed PCD whose LZF stream is one literal run per 32 bytes (valid LZF, no back references)."""
    stream = b"".join(bytes([len(c) - 1]) + c for c in (columns[i : i + 32] for i in range(0, len(columns), 32)))
    head = f"VERSION 0.7\n{fields}WIDTH {n}\nHEIGHT 1\nPOINTS {n}\nDATA binary_compressed\n".encode()
    return head + np.array([len(stream), len(columns)], dtype="<u4").tobytes() + stream


def test_binary_compressed_is_field_by_field_and_counts_keep_the_first(tmp_path: Path) -> None:
    (tmp_path / "c.pcd").write_bytes(_compressed(bytes([1, 2, 3, 10, 20, 30, 7, 8, 9]), 3))
    pcd = read_pcd(tmp_path / "c.pcd")
    assert pcd.xyz.tolist() == [[1, 10, 7], [2, 20, 8], [3, 30, 9]]
    # COUNT 2: a field's column holds both elements of each point in turn; the first is kept
    fields = "FIELDS x y z\nSIZE 1 1 1\nTYPE U U U\nCOUNT 2 1 1\n"
    (tmp_path / "c2.pcd").write_bytes(_compressed(bytes([1, 91, 2, 92, 5, 6, 7, 8]), 2, fields))
    assert read_pcd(tmp_path / "c2.pcd").xyz.tolist() == [[1, 5, 7], [2, 6, 8]]
    head = HEAD.replace("COUNT 1 1 1 1", "COUNT 1 1 1 2")
    rows = "1 2 3 0.5 99\n4 5 6 1 98\n"
    (tmp_path / "a.pcd").write_text(head + "POINTS 2\nDATA ascii\n" + rows)
    assert read_pcd(tmp_path / "a.pcd").fields["intensity"].tolist() == [0.5, 1]


def test_header_variants(tmp_path: Path) -> None:
    # COLUMNS (PCD 0.6) names the fields; without POINTS the count is WIDTH x HEIGHT
    old = "VERSION .6\nCOLUMNS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 2\nDATA ascii\n"
    (tmp_path / "o.pcd").write_text(old + "1 2 3\n4 5 6\n7 8 9\n10 11 12\n")
    pcd = read_pcd(tmp_path / "o.pcd")
    assert pcd.xyz.shape == (4, 3) and pcd.xyz[-1].tolist() == [10, 11, 12]
    np.testing.assert_array_equal(pcd.viewpoint, np.eye(4))  # no VIEWPOINT: identity
    # an integer field written as 1.0 reads as 1; rgb packed in a float (PCL) unpacks to R G B
    rgb = np.array([0x00FF8001], dtype="<u4").view("<f4")[0]
    head = "VERSION 0.7\nFIELDS x y z rgb label\nSIZE 4 4 4 4 4\nTYPE F F F F U\nWIDTH 1\nPOINTS 1\nDATA ascii\n"
    (tmp_path / "c.pcd").write_text(head + f"1 2 3 {float(rgb)!r} 7.0\n")
    pcd = read_pcd(tmp_path / "c.pcd")
    assert pcd.fields["label"].tolist() == [7] and pcd.colors is not None
    assert pcd.colors.tolist() == [[0xFF, 0x80, 0x01]]


def test_pcd_reader_ascii_and_malformed_files(tmp_path: Path) -> None:
    """Every malformed file gives one InputError naming it (the cases below were refused before the reader was
    shared, and still are; binary_compressed is read now, so a compressed file is refused only when broken)."""
    (tmp_path / "a.pcd").write_text(HEAD + "VIEWPOINT 1 2 3 0 0 0 1\nPOINTS 2\nDATA ascii\n1 2 3 0.5\n4 5 6 1\n")
    pcd = read_pcd(tmp_path / "a.pcd")
    np.testing.assert_array_equal(pcd.xyz, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(pcd.fields["intensity"], [0.5, 1])
    # qw qx qy qz = 0 0 0 1: a half turn about z
    np.testing.assert_allclose(pcd.viewpoint, [[-1, 0, 0, 1], [0, -1, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]], atol=1e-15)
    sizes, sizes4 = (np.array([k, 32], dtype="<u4").tobytes().decode("latin-1") for k in (5, 4))
    bad = {
        "c.pcd": (HEAD + "POINTS 2\nDATA binary_compressed\n", "end before their two sizes"),
        "c2.pcd": (HEAD + "POINTS 2\nDATA binary_compressed\n" + "x" * 8, "unpack to 2021161080 bytes, not 2 points"),
        "c3.pcd": (HEAD + "POINTS 2\nDATA binary_compressed\n" + sizes + "\x1f", "holds 1 of its 5"),
        "c4.pcd": (HEAD + "POINTS 2\nDATA binary_compressed\n" + sizes4 + "\x20\x05ab", "do not unpack"),
        "t.pcd": (HEAD + "POINTS 2\nDATA binary\n" + "x" * 8, "holds 8 data bytes for 2 points of 16 bytes"),
        "v.pcd": (HEAD + "VIEWPOINT 1 2 3\nPOINTS 2\nDATA ascii\n1 2 3 0\n4 5 6 0\n", "VIEWPOINT needs 7 values"),
        "n.pcd": ("hello world\n", "unexpected header line"),
        "h.pcd": (HEAD.replace("SIZE 4 4 4 4", "SIZE 4 4 4 2") + "POINTS 0\nDATA binary\n", "malformed PCD header"),
        "r.pcd": (HEAD + "POINTS 2\nDATA ascii\n1 2 3 0\n", "has 1 ascii rows for POINTS 2"),
        "w.pcd": (HEAD + "POINTS 2\nDATA ascii\n1 2 3 0\n4 5 6\n", "ascii row 2 has 3 values; the header names 4"),
        "s.pcd": (HEAD + "POINTS 2\nDATA ascii\n1 2 3 0\n4 5 six 0\n", "ascii field z holds a value that is not"),
        "k.pcd": (HEAD + "POINTS 2\nDATA lzf\n", "PCD DATA lzf is not supported"),
        "d.pcd": (HEAD + "POINTS 2\nDATA\n", r"PCD DATA \(none\) is not supported"),
        "x.pcd": (HEAD.replace("x y z", "a b z") + "POINTS 0\nDATA binary\n", "has no x field"),
        "e.pcd": (HEAD, "no DATA line"),
    }
    for name, (text, problem) in bad.items():
        (tmp_path / name).write_bytes(text.encode("latin-1"))
        with pytest.raises(InputError, match=rf"{name}: .*{problem}"):
            read_pcd(tmp_path / name)
    with pytest.raises(InputError, match="PCD file not found"):
        read_pcd(tmp_path / "missing.pcd")
