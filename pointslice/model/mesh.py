"""Meshes (STL, OBJ, PLY, 3MF, OFF, GLB through trimesh: the ``mesh`` extra) and point clouds.

A mesh is sampled like a surface, triangle by triangle, with the same density guarantee, so a
mesh with holes, flipped or duplicate faces is sliced as robustly as a broken NURBS model: its
topology is never used. A point cloud (a PLY without faces, XYZ/CSV text, PCD, legacy VTK
points, LAS/LAZ) is sliced as it is.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import ModelError, require
from .model import Model

MESH_EXTS = (".stl", ".obj", ".ply", ".3mf", ".off", ".glb", ".gltf")
CLOUD_EXTS = (".xyz", ".csv", ".txt", ".pts", ".pcd", ".vtk", ".las", ".laz")


def read_mesh(path: Path) -> Model:
    trimesh = require("trimesh", "mesh")
    try:
        loaded = trimesh.load(str(path), force="mesh" if path.suffix.lower() != ".ply" else None)
    except Exception as exc:  # trimesh raises many kinds on a corrupt file
        raise ModelError(f"{path}: not a readable mesh ({type(exc).__name__}: {exc})") from None
    if isinstance(loaded, trimesh.Scene):
        loaded = loaded.dump(concatenate=True) if loaded.geometry else None
    if loaded is None:
        raise ModelError(f"{path}: the file holds no geometry")
    faces = getattr(loaded, "faces", None)
    verts = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), dtype=np.float64)
    if faces is None or len(faces) == 0:
        if len(verts) == 0:
            raise ModelError(f"{path}: the file holds no triangles or points")
        return Model(points=verts, source=str(path))
    tri = verts[np.asarray(faces)]
    # degenerate (zero-area) triangles carry no surface; drop them, keep everything else
    area = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    notes = []
    if (area <= 0).any():
        notes.append(f"{path}: dropped {(area <= 0).sum()} degenerate triangle(s)")
    tri = tri[area > 0]
    if not len(tri):
        raise ModelError(f"{path}: every triangle is degenerate")
    return Model(triangles=tri, source=str(path), notes=tuple(notes))


def _lzf_decompress(data: bytes, size: int) -> bytes:
    """LZF (liblzf) decompression, as PCD's binary_compressed uses it."""
    out = bytearray(size)
    i = o = 0
    n = len(data)
    while i < n:
        ctrl = data[i]
        i += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            length = ctrl + 1
            out[o : o + length] = data[i : i + length]
            i += length
            o += length
        else:  # back reference
            length = ctrl >> 5
            ref = o - ((ctrl & 0x1F) << 8) - 1
            if length == 7:
                length += data[i]
                i += 1
            ref -= data[i]
            i += 1
            length += 2
            if ref < 0:
                raise ValueError("corrupt LZF data")
            for _ in range(length):  # may overlap itself: byte by byte
                out[o] = out[ref]
                o += 1
                ref += 1
    if o != size:
        raise ValueError(f"LZF data decompressed to {o} bytes, header says {size}")
    return bytes(out)


_PCD_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("I", 1): "<i1", ("I", 2): "<i2", ("I", 4): "<i4",
              ("I", 8): "<i8", ("U", 1): "<u1", ("U", 2): "<u2", ("U", 4): "<u4", ("U", 8): "<u8"}


def read_pcd(path: Path) -> np.ndarray:
    """x, y, z of a PCD file (ascii, binary or binary_compressed)."""
    raw = path.read_bytes()
    header, pos = {}, 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            raise ModelError(f"{path}: PCD header has no DATA line")
        line = raw[pos:end].decode("ascii", "replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, _, rest = line.partition(" ")
        header[key.upper()] = rest.split()
        if key.upper() == "DATA":
            break
    try:
        fields = header["FIELDS"]
        sizes = [int(v) for v in header["SIZE"]]
        types = header["TYPE"]
        counts = [int(v) for v in header.get("COUNT", ["1"] * len(fields))]
        n = int(header["POINTS"][0])
        kind = header["DATA"][0].lower()
        dtype = np.dtype([(f if c == 1 else f"{f}", _PCD_TYPES[(t, s)], (c,) if c > 1 else ())
                          for f, s, t, c in zip(fields, sizes, types, counts)])
    except (KeyError, ValueError, IndexError) as exc:
        raise ModelError(f"{path}: PCD header is incomplete or unsupported ({exc})") from None
    if not {"x", "y", "z"} <= set(fields):
        raise ModelError(f"{path}: PCD has no x, y, z fields (fields: {' '.join(fields)})")
    try:
        if kind == "ascii":
            vals = np.loadtxt(raw[pos:].decode("ascii", "replace").splitlines(), ndmin=2)
            cols = np.cumsum([0] + counts)
            xyz = np.column_stack([vals[:, cols[fields.index(a)]] for a in "xyz"])
        elif kind == "binary":
            arr = np.frombuffer(raw, dtype=dtype, count=n, offset=pos)
            xyz = np.column_stack([arr[a] for a in "xyz"])
        elif kind == "binary_compressed":
            csize, usize = np.frombuffer(raw, dtype="<u4", count=2, offset=pos)
            data = _lzf_decompress(raw[pos + 8 : pos + 8 + int(csize)], int(usize))
            # column-major: all values of the first field, then the second, ...
            off, cols = 0, {}
            for f, sz, t, c in zip(fields, sizes, types, counts):
                width = n * sz * c
                cols[f] = np.frombuffer(data, dtype=_PCD_TYPES[(t, sz)], count=n * c, offset=off)[::c]
                off += width
            xyz = np.column_stack([cols[a] for a in "xyz"])
        else:
            raise ModelError(f"{path}: PCD DATA {kind!r} is not ascii, binary or binary_compressed")
    except ValueError as exc:
        raise ModelError(f"{path}: corrupt or truncated PCD data ({exc})") from None
    return xyz.astype(np.float64)


def read_vtk_points(path: Path) -> np.ndarray:
    """The POINTS of a legacy ASCII VTK file."""
    text = path.read_text(errors="replace")
    m = re.search(r"^POINTS\s+(\d+)\s+\w+\s*$", text, flags=re.MULTILINE)
    if not m:
        raise ModelError(f"{path}: no POINTS section (only legacy ASCII VTK is read)")
    n = int(m.group(1))
    vals = np.array(text[m.end() :].split()[: 3 * n], dtype=np.float64) if n else np.zeros(0)
    if len(vals) != 3 * n:
        raise ModelError(f"{path}: POINTS section is truncated ({len(vals) // 3} of {n} points)")
    return vals.reshape(n, 3)


def read_text_points(path: Path) -> np.ndarray:
    """x, y, z from the first three columns of a whitespace- or comma-separated file."""
    rows = []
    for line in path.read_text(errors="replace").splitlines():
        parts = line.replace(",", " ").replace(";", " ").split()
        if len(parts) < 3:
            continue
        try:
            rows.append([float(v) for v in parts[:3]])
        except ValueError:
            continue  # a header line
    if not rows:
        raise ModelError(f"{path}: no lines with three numbers")
    return np.array(rows)


def read_cloud(path: Path) -> Model:
    ext = path.suffix.lower()
    if ext == ".pcd":
        pts = read_pcd(path)
    elif ext == ".vtk":
        pts = read_vtk_points(path)
    elif ext in (".las", ".laz"):
        laspy = require("laspy", "mesh")
        try:
            las = laspy.read(str(path))
        except Exception as exc:
            raise ModelError(f"{path}: not a readable LAS/LAZ file ({exc})") from None
        pts = np.column_stack([las.x, las.y, las.z]).astype(np.float64)
    else:
        pts = read_text_points(path)
    pts = pts[np.all(np.isfinite(pts), axis=1)]  # scanners write NaN for missing returns
    if not len(pts):
        raise ModelError(f"{path}: no finite points")
    return Model(points=pts, source=str(path))


def cloud_spacing(points, sample=20000, seed=0):
    """Typical and worst spacing of a cloud: the median and 95th percentile nearest-neighbour distance."""
    from scipy.spatial import cKDTree

    pts = np.asarray(points)
    rng = np.random.default_rng(seed)
    q = pts if len(pts) <= sample else pts[rng.choice(len(pts), sample, replace=False)]
    d = cKDTree(pts).query(q, k=2)[0][:, 1]
    return float(np.median(d)), float(np.percentile(d, 95))
