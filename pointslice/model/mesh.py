"""Meshes (STL, OBJ, PLY, 3MF, OFF, GLB through trimesh: the ``mesh`` extra) and point clouds.

A mesh is sampled like a surface, triangle by triangle, with the same density guarantee, so a
mesh with holes, flipped or duplicate faces is sliced as robustly as a broken NURBS model: its
topology is never used. A point cloud (a PLY without faces, XYZ/CSV text, PCD, legacy VTK
points, LAS/LAZ) is sliced as it is.
"""

from __future__ import annotations

import io
import re
import warnings
from pathlib import Path

import numpy as np
from numba import njit

from ..errors import MissingExtraError, ModelError, require
from .model import Model

#: Bytes of memory per byte of a mesh file while trimesh reads it and the triangles are kept.
MESH_MEMORY_FACTOR = 8
#: Bytes of memory per point of a cloud while it is read, sorted and its spacing measured.
CLOUD_BYTES_PER_POINT = 24 * 5
#: Longest text line read from a cloud or VTK file (a longer one is not a point line).
MAX_LINE = 1 << 16
#: Most bytes of a PCD or VTK header.
MAX_HEADER = 1 << 16
#: Best ratio LZF reaches (a 264-byte back reference in 3 bytes).
LZF_MAX_RATIO = 90
#: Bytes read at a time from text files.
CHUNK = 1 << 22


def _available():
    from ..api import available_memory

    return available_memory()


def _check_memory(path: Path, need: float, what: str):
    """Refuse a file whose contents would not fit in memory, before reading them."""
    avail = _available()
    if avail is not None and need > avail / 2:
        raise ModelError(f"{path}: {what} would need about {need / 2**30:.3g} GiB of memory "
                         f"({avail / 2**30:.3g} GiB available)")


def read_mesh(path: Path) -> Model:
    trimesh = require("trimesh", "mesh")
    if path.suffix.lower() == ".3mf":
        try:
            require("lxml", "mesh")  # trimesh reads 3MF's XML with lxml
        except MissingExtraError:
            raise MissingExtraError(f"{path}: reading .3mf needs lxml: pip install 'pointslice[mesh]'") from None
    size = path.stat().st_size
    _check_memory(path, size * MESH_MEMORY_FACTOR, f"a {size / 2**30:.3g} GiB mesh")
    ext = path.suffix.lower()
    if ext == ".stl":
        _check_stl(path, size)
    elif ext == ".ply":
        _check_ply(path, size)
    try:
        loaded = trimesh.load(str(path), force="mesh" if path.suffix.lower() != ".ply" else None)
    except MemoryError:
        raise
    except OSError as exc:
        if exc.errno is not None and exc.filename is not None:
            raise  # the system's own (permission denied, an I/O error): the CLI names the file
        # trimesh's own "file not found" for a reference inside the file (a .gltf buffer, say)
        raise ModelError(f"{path}: not a readable mesh ({type(exc).__name__}: {_first_line(exc)})") from None
    except ImportError:
        # trimesh guesses the encoding of text that is not UTF-8 with an optional package
        raise ModelError(f"{path}: not a readable mesh (binary data where text was expected)") from None
    except Exception as exc:  # trimesh raises many kinds on a corrupt file
        raise ModelError(f"{path}: not a readable mesh ({type(exc).__name__}: {_first_line(exc)})") from None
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


#: Bytes of one binary STL triangle record, and of the header with the count.
STL_RECORD, STL_HEADER = 50, 84
#: Bytes of one value of each PLY property type.
_PLY_SIZES = {"char": 1, "uchar": 1, "int8": 1, "uint8": 1, "short": 2, "ushort": 2, "int16": 2,
              "uint16": 2, "int": 4, "uint": 4, "int32": 4, "uint32": 4, "float": 4, "float32": 4,
              "double": 8, "float64": 8}


def _check_stl(path: Path, size: int):
    """A binary STL's triangle count must match its size; anything else must be ASCII STL."""
    with open(path, "rb") as fh:
        head = fh.read(STL_HEADER)
    if len(head) == STL_HEADER:
        count = int.from_bytes(head[80:84], "little")
        if size == STL_HEADER + STL_RECORD * count:
            return
    if head.lstrip()[:5].lower() == b"solid":
        try:
            head.decode("ascii")
            return
        except UnicodeDecodeError:
            pass
    claim = f"its header's {count:,} triangles need {STL_HEADER + STL_RECORD * count:,} bytes, " \
        if len(head) == STL_HEADER else ""
    raise ModelError(f"{path}: neither a binary STL ({claim}the file has {size:,}) nor an ASCII one")


def _check_ply(path: Path, size: int):
    """Every PLY element count must fit in the bytes after the header."""
    with open(path, "rb") as fh:
        lines = _header_lines(fh, path, "END_HEADER", "PLY")
        left = size - fh.tell()
    fmt, need, elements = "ascii", 0, []
    for line in lines:
        words = line.split()
        if len(words) >= 2 and words[0] == "format":
            fmt = words[1]
        elif len(words) >= 3 and words[0] == "element":
            try:
                elements.append([words[1], int(words[2]), 0])
            except ValueError:
                raise ModelError(f"{path}: PLY element line {line[:60]!r} has no count") from None
        elif len(words) >= 3 and words[0] == "property" and elements:
            # an ASCII value takes at least 2 bytes; a binary list at least its count
            per = 2 if fmt == "ascii" else _PLY_SIZES.get(words[2 if words[1] == "list" else 1], 1)
            elements[-1][2] += per
    for name, count, per in elements:
        if count < 0:
            raise ModelError(f"{path}: PLY element {name!r} has a negative count")
        need += count * max(per, 1)
    if need > left:
        shown = ", ".join(f"{c:,} {n}" for n, c, _ in elements)
        raise ModelError(f"{path}: the PLY header claims {shown}, at least {need:,} bytes; the file holds "
                         f"{left:,} after it: truncated or corrupt")


def _first_line(exc, limit=200):
    text = str(exc).strip().splitlines()
    return text[0][:limit] if text else ""


@njit(cache=True)
def _lzf_kernel(src, out):
    """LZF decoding into ``out``; returns the bytes written, or -1 where the stream is corrupt
    (a reference before the start, a run past either end)."""
    i = o = 0
    n, size = len(src), len(out)
    while i < n:
        ctrl = src[i]
        i += 1
        if ctrl < 32:  # literal run of ctrl + 1 bytes
            length = ctrl + 1
            if i + length > n or o + length > size:
                return -1
            out[o : o + length] = src[i : i + length]
            i += length
            o += length
        else:  # back reference
            length = ctrl >> 5
            ref = o - ((ctrl & 0x1F) << 8) - 1
            if length == 7:
                if i >= n:
                    return -1
                length += src[i]
                i += 1
            if i >= n:
                return -1
            ref -= src[i]
            i += 1
            length += 2
            if ref < 0 or o + length > size:
                return -1
            for _ in range(length):  # may overlap itself: byte by byte
                out[o] = out[ref]
                o += 1
                ref += 1
    return o


def _lzf_decompress(data: bytes, size: int) -> bytes:
    """LZF (liblzf) decompression, as PCD's binary_compressed uses it."""
    out = np.empty(size, np.uint8)
    got = _lzf_kernel(np.frombuffer(data, np.uint8), out)
    if got < 0:
        raise ValueError("corrupt LZF data")
    if got != size:
        raise ValueError(f"LZF data decompressed to {got} bytes, header says {size}")
    return out.tobytes()


_PCD_TYPES = {("F", 4): "<f4", ("F", 8): "<f8", ("I", 1): "<i1", ("I", 2): "<i2", ("I", 4): "<i4",
              ("I", 8): "<i8", ("U", 1): "<u1", ("U", 2): "<u2", ("U", 4): "<u4", ("U", 8): "<u8"}


def _header_lines(fh, path, last_key, kind):
    """Header lines of a PCD/VTK file up to the line starting with ``last_key`` (bounded)."""
    lines, read = [], 0
    while True:
        line = fh.readline(MAX_LINE)
        read += len(line)
        if not line or read > MAX_HEADER:
            raise ModelError(f"{path}: {kind} header has no {last_key} line in its first {MAX_HEADER:,} bytes")
        text = line.decode("ascii", "replace").strip()
        lines.append(text)
        if text.upper().startswith(last_key):
            return lines


def _pcd_header(fh, path):
    header = {}
    for line in _header_lines(fh, path, "DATA", "PCD"):
        if line and not line.startswith("#"):
            key, _, rest = line.partition(" ")
            header[key.upper()] = rest.split()
    try:
        fields = header["FIELDS"]
        sizes = [int(v) for v in header["SIZE"]]
        types = header["TYPE"]
        counts = [int(v) for v in header.get("COUNT", ["1"] * len(fields))]
        n = int(header["POINTS"][0])
        kind = header["DATA"][0].lower()
        if not (len(fields) == len(sizes) == len(types) == len(counts)) or n < 0 or min(counts) < 1:
            raise ValueError("FIELDS, SIZE, TYPE and COUNT disagree")
        kinds = [_PCD_TYPES[(t, sz)] for t, sz in zip(types, sizes)]
    except (KeyError, ValueError, IndexError) as exc:
        raise ModelError(f"{path}: PCD header is incomplete or unsupported ({exc})") from None
    if not {"x", "y", "z"} <= set(fields):
        raise ModelError(f"{path}: PCD has no x, y, z fields (fields: {' '.join(fields)})")
    return fields, sizes, kinds, counts, n, kind


def read_pcd(path: Path) -> np.ndarray:
    """x, y, z of a PCD file (ascii, binary or binary_compressed).

    The header's point count is checked against the file's real size before anything is
    allocated, and the data is read in one pass of known length.
    """
    total = path.stat().st_size
    with open(path, "rb") as fh:
        fields, sizes, kinds, counts, n, kind = _pcd_header(fh, path)
        left = total - fh.tell()
        row = sum(sz * c for sz, c in zip(sizes, counts))
        claim = f"the header claims {n:,} points"
        if kind in ("binary", "binary_compressed") and n * row > left * (LZF_MAX_RATIO if kind != "binary" else 1):
            raise ModelError(f"{path}: {claim} ({n * row:,} bytes), the file holds {left:,}: truncated or corrupt")
        if kind == "ascii" and n * 2 * len(fields) > left:
            raise ModelError(f"{path}: {claim}, the file's {left:,} bytes cannot hold them: truncated or corrupt")
        _check_memory(path, n * (row + CLOUD_BYTES_PER_POINT), f"{claim}, which")
        try:
            if kind == "ascii":
                cols = np.cumsum([0] + counts)
                vals = np.loadtxt(fh, ndmin=2, max_rows=n, usecols=[int(cols[fields.index(a)]) for a in "xyz"])
                if len(vals) != n:
                    raise ValueError(f"{len(vals)} of {n} points")
                xyz = vals
            elif kind == "binary":
                dtype = np.dtype([(f, k, (c,) if c > 1 else ()) for f, k, c in zip(fields, kinds, counts)])
                arr = np.fromfile(fh, dtype=dtype, count=n)
                if len(arr) != n:
                    raise ValueError(f"{len(arr)} of {n} points")
                xyz = np.column_stack([arr[a] for a in "xyz"])
            elif kind == "binary_compressed":
                xyz = _pcd_compressed(fh, path, fields, sizes, kinds, counts, n, left)
            else:
                raise ModelError(f"{path}: PCD DATA {kind!r} is not ascii, binary or binary_compressed")
        except (ValueError, IndexError) as exc:
            raise ModelError(f"{path}: corrupt or truncated PCD data ({_first_line(exc)})") from None
    return np.asarray(xyz, dtype=np.float64)


def _pcd_compressed(fh, path, fields, sizes, kinds, counts, n, left):
    """binary_compressed: two uint32 sizes, then LZF of the fields one after the other."""
    head = fh.read(8)
    if len(head) != 8:
        raise ValueError("no compressed sizes")
    csize, usize = (int(v) for v in np.frombuffer(head, dtype="<u4", count=2))
    row = sum(sz * c for sz, c in zip(sizes, counts))
    if usize != n * row:
        raise ValueError(f"uncompressed size {usize:,} is not {n:,} points x {row} bytes")
    if csize > left - 8 or usize > csize * LZF_MAX_RATIO + 64:
        raise ValueError(f"compressed size {csize:,} does not fit the file's {left - 8:,} bytes or "
                         f"the {usize:,} claimed")
    data = _lzf_decompress(fh.read(csize), usize)
    # column-major: all values of the first field, then the second, ...
    off, cols = 0, {}
    for f, sz, k, c in zip(fields, sizes, kinds, counts):
        cols[f] = np.frombuffer(data, dtype=k, count=n * c, offset=off)[::c]
        off += n * sz * c
    return np.column_stack([cols[a] for a in "xyz"])


def _text_chunks(fh):
    """Text of a file in chunks that end at a line end (a line longer than MAX_LINE is cut)."""
    tail = ""
    while True:
        chunk = fh.read(CHUNK)
        if not chunk:
            if tail:
                yield tail
            return
        text = tail + chunk
        cut = text.rfind("\n")
        if cut < 0:
            # no line end yet: keep at most MAX_LINE of it (such a line holds no point)
            tail = text[-MAX_LINE:]
            continue
        tail = text[cut + 1 :][-MAX_LINE:]
        yield text[: cut + 1]


def _parse_xyz(text):
    """(k, 3) float64: the first three numbers of every line that starts with three."""
    text = text.replace(",", " ").replace(";", " ")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            vals = np.loadtxt(io.StringIO(text), usecols=(0, 1, 2), ndmin=2, comments=None)
        return vals.reshape(-1, 3)
    except (ValueError, IndexError):
        pass
    rows = []
    for line in text.splitlines():
        parts = line.split()
        if len(parts) < 3:
            continue
        try:
            rows.append([float(v) for v in parts[:3]])
        except ValueError:
            continue  # a header line
    return np.array(rows, dtype=np.float64).reshape(-1, 3)


def read_vtk_points(path: Path) -> np.ndarray:
    """The POINTS of a legacy ASCII VTK file, read in chunks; the count is checked first."""
    total = path.stat().st_size
    with open(path, "rb") as fh:
        lines = _header_lines(fh, path, "POINTS", "VTK")
        if len(lines) > 2 and lines[2].upper().startswith("BINARY"):
            raise ModelError(f"{path}: a binary legacy VTK file (only ASCII legacy VTK is read)")
        m = re.match(r"^POINTS\s+(\d+)\s+\w+\s*$", lines[-1], flags=re.IGNORECASE)
        if not m:
            raise ModelError(f"{path}: the POINTS line {lines[-1][:60]!r} is not 'POINTS n type'")
        n = int(m.group(1))
        left = total - fh.tell()
        if 6 * n > left:  # "x y z" takes at least 6 bytes a point
            raise ModelError(f"{path}: the header claims {n:,} points, the file's {left:,} bytes cannot "
                             f"hold them: truncated or corrupt")
        _check_memory(path, n * CLOUD_BYTES_PER_POINT, f"{n:,} points")
        vals = np.empty(3 * n)
        got = 0
        for text in _text_chunks(io.TextIOWrapper(fh, encoding="ascii", errors="replace")):
            # the points end where the next section's words begin
            words = re.split(r"(?m)^\s*[A-Za-z]", text, maxsplit=1)
            try:
                part = np.array(words[0].split()[: 3 * n - got], dtype=np.float64)
            except ValueError as exc:
                raise ModelError(f"{path}: POINTS section is not numbers ({_first_line(exc)})") from None
            vals[got : got + len(part)] = part
            got += len(part)
            if got == 3 * n or len(words) > 1:
                break
    if got != 3 * n:
        raise ModelError(f"{path}: POINTS section is truncated ({got // 3} of {n} points)")
    return vals.reshape(n, 3)


def read_text_points(path: Path) -> np.ndarray:
    """x, y, z from the first three columns of a whitespace- or comma-separated file.

    Read in chunks; the file's size and the length of its first lines say first whether the
    points would fit in memory.
    """
    size = path.stat().st_size
    with open(path, encoding="utf-8", errors="replace") as fh:
        head = fh.read(1 << 20)
        lines = [ln for ln in head.splitlines() if len(ln.replace(",", " ").split()) >= 3]
        # the bytes of the point lines seen (not of the whole head: the rest may be anything)
        per_line = max(6.0, sum(len(ln) + 1 for ln in lines) / len(lines)) if lines else 6.0
        n_est = size / per_line
        _check_memory(path, n_est * CLOUD_BYTES_PER_POINT, f"about {n_est:.3g} points")
        fh.seek(0)
        parts = [_parse_xyz(text) for text in _text_chunks(fh)]
    pts = np.concatenate(parts) if parts else np.zeros((0, 3))
    if not len(pts):
        raise ModelError(f"{path}: no lines with three numbers")
    return pts


def read_las(path: Path) -> np.ndarray:
    laspy = require("laspy", "mesh")
    try:
        with laspy.open(str(path)) as reader:
            h = reader.header
            n = int(h.point_count)
            if path.suffix.lower() == ".las":
                need = int(h.offset_to_point_data) + n * int(h.point_format.size)
                if need > path.stat().st_size:
                    raise ModelError(f"{path}: the header claims {n:,} points ({need:,} bytes), the file "
                                     f"holds {path.stat().st_size:,}: truncated or corrupt")
            _check_memory(path, n * CLOUD_BYTES_PER_POINT, f"{n:,} points")
            las = reader.read()
    except (ModelError, OSError, MemoryError):
        raise
    except Exception as exc:
        raise ModelError(f"{path}: not a readable LAS/LAZ file ({_first_line(exc)})") from None
    return np.column_stack([las.x, las.y, las.z]).astype(np.float64)


def read_cloud(path: Path) -> Model:
    ext = path.suffix.lower()
    if ext == ".pcd":
        pts = read_pcd(path)
    elif ext == ".vtk":
        pts = read_vtk_points(path)
    elif ext in (".las", ".laz"):
        pts = read_las(path)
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
    if len(pts) < 2:
        raise ModelError(f"a cloud of {len(pts)} point(s) has no spacing to slice by")
    rng = np.random.default_rng(seed)
    q = pts if len(pts) <= sample else pts[rng.choice(len(pts), sample, replace=False)]
    d = cKDTree(pts).query(q, k=2)[0][:, 1]
    return float(np.median(d)), float(np.percentile(d, 95))
