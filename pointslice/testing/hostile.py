"""Hostile inputs for the command line: broken files of every type, bad values, odd paths.

Each :class:`Case` writes its inputs into a scratch folder and gives the CLI arguments; the
test suite (``tests/test_hostile.py``) and ``benchmarks/hostile.py`` run the same cases and
check the same things: exit status, one line on stderr, no traceback, nothing left in OUT and
nothing written outside it.
"""

from __future__ import annotations

import math
import os
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

#: Slicing options that keep every case fast (a small model, few layers, one process).
FAST = ["--layer-height", "1", "--epsilon", "0.2", "--jobs", "1"]

#: Classes of broken files: a refusal names the file.
FILE_GROUPS = ("empty", "random", "truncated", "misnamed", "header", "nan", "degenerate", "names")

#: Accepted outcome of a case.
REFUSED = (2,)
EITHER = (0, 2)  # e.g. a truncated text cloud is still a (smaller) valid cloud


@dataclass(frozen=True)
class Case:
    """One hostile run.

    Attributes
    ----------
    name : str
    group : str
        The class of input (empty, random, truncated, misnamed, header, nan, degenerate, ...).
    make : callable(folder: Path) -> list of str
        Writes the inputs into ``folder``; returns the arguments after ``pointslice``, with
        ``{out}`` where the output folder goes.
    expect : tuple of int
        Exit statuses that count as handled.
    needs : str
        Why the case cannot run here, checked by :func:`missing` ("" when it can).
    """

    name: str
    group: str
    make: Callable[[Path], list]
    expect: tuple = REFUSED
    needs: str = ""
    words: tuple = field(default=())


def children(pid):
    """Child pids of ``pid``, from /proc (no psutil needed)."""
    kids = set()
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            kids.update(int(k) for k in (task / "children").read_text().split())
        except OSError:
            pass
    return kids


def alive(pid):
    """Whether ``pid`` runs (a zombie, dead but not yet reaped, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # it exists; the stat below says whether it still runs
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(") ")[-1][0] != "Z"
    except OSError:
        return False


def survivors(pids, within=5.0):
    """The pids still running after ``within`` seconds, each then killed so no test leaks one."""
    import signal
    import time

    deadline = time.monotonic() + within
    while time.monotonic() < deadline and any(alive(k) for k in pids):
        time.sleep(0.05)
    left = [k for k in pids if alive(k)]
    for k in left:
        os.kill(k, signal.SIGKILL)
    return left


def _rng(seed=0):
    return np.random.default_rng(seed)


def sphere_points(n=1500, r=5.0, seed=0):
    """(n, 3) points on a sphere of radius r, above z = 0."""
    p = _rng(seed).normal(size=(n, 3))
    return p / np.linalg.norm(p, axis=1)[:, None] * r + [0, 0, r]


def teapot_text():
    return resources.files("pointslice.model").joinpath("data/teapot.bpt").read_text()


def bpt_text(patches):
    """A .bpt file of (p+1, q+1, 3) control nets."""
    out = [str(len(patches))]
    for cp in patches:
        cp = np.asarray(cp, float)
        out.append(f"{cp.shape[0] - 1} {cp.shape[1] - 1}")
        out += [" ".join(repr(float(v)) for v in row) for row in cp.reshape(-1, 3)]
    return "\n".join(out) + "\n"


def small_bpt():
    """One bicubic patch (a curved 10 x 10 mm sheet, a few mm tall): fast to slice."""
    u, v = np.meshgrid(np.linspace(0, 10, 4), np.linspace(0, 10, 4), indexing="ij")
    cp = np.stack([u, v, 2 + np.sin(u / 3) * 2 + v / 4], axis=-1)
    return bpt_text([cp])


def xyz_text(pts):
    return "".join(f"{x:.6f} {y:.6f} {z:.6f}\n" for x, y, z in pts)


def pcd_bytes(pts, kind="ascii", points=None):
    n = len(pts) if points is None else points
    head = (f"VERSION .7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH {n}\nHEIGHT 1\n"
            f"VIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {kind}\n").encode()
    if kind == "ascii":
        return head + xyz_text(pts).encode()
    if kind == "binary":
        return head + np.asarray(pts, "<f4").tobytes()
    # binary_compressed with a literal-only LZF stream
    raw = np.asarray(pts, "<f4").T.tobytes()
    lzf = b"".join(bytes([len(raw[i:i + 32]) - 1]) + raw[i:i + 32] for i in range(0, len(raw), 32))
    return head + struct.pack("<II", len(lzf), len(raw)) + lzf


def vtk_text(pts, points=None):
    n = len(pts) if points is None else points
    return (f"# vtk DataFile Version 3.0\npoints\nASCII\nDATASET POLYDATA\nPOINTS {n} float\n"
            + xyz_text(pts))


def stl_bytes(tri=None, count=None):
    """Binary STL of an octahedron (or the given triangles); ``count`` overrides the header."""
    if tri is None:
        v = np.array([[5, 0, 5], [0, 5, 5], [-5, 0, 5], [0, -5, 5], [0, 0, 10], [0, 0, 0]], float)
        f = [(0, 1, 4), (1, 2, 4), (2, 3, 4), (3, 0, 4), (1, 0, 5), (2, 1, 5), (3, 2, 5), (0, 3, 5)]
        tri = v[np.array(f)]
    rec = b"".join(struct.pack("<12fH", 0, 0, 0, *t.ravel(), 0) for t in tri)
    return b"\0" * 80 + struct.pack("<I", len(tri) if count is None else count) + rec


def obj_text():
    v = "v 5 0 5\nv 0 5 5\nv -5 0 5\nv 0 -5 5\nv 0 0 10\nv 0 0 0\n"
    f = "f 1 2 5\nf 2 3 5\nf 3 4 5\nf 4 1 5\nf 2 1 6\nf 3 2 6\nf 4 3 6\nf 1 4 6\n"
    return v + f


def ply_text(vertices=None):
    n = 6 if vertices is None else vertices
    return (f"ply\nformat ascii 1.0\nelement vertex {n}\nproperty float x\nproperty float y\nproperty float z\n"
            "element face 8\nproperty list uchar int vertex_indices\nend_header\n"
            "5 0 5\n0 5 5\n-5 0 5\n0 -5 5\n0 0 10\n0 0 0\n"
            "3 0 1 4\n3 1 2 4\n3 2 3 4\n3 3 0 4\n3 1 0 5\n3 2 1 5\n3 3 2 5\n3 0 3 5\n")


def las_bytes(pts, count=None):
    """A minimal LAS 1.2 file (point format 0) written by hand; ``count`` overrides the header."""
    scale = 0.001
    n = len(pts) if count is None else count
    header = bytearray(227)
    header[0:4] = b"LASF"
    struct.pack_into("<BB", header, 24, 1, 2)
    struct.pack_into("<H", header, 94, 227)  # header size
    struct.pack_into("<I", header, 96, 227)  # offset to point data
    struct.pack_into("<I", header, 100, 0)  # VLRs
    struct.pack_into("<BH", header, 104, 0, 20)  # format 0, 20 bytes a point
    struct.pack_into("<I", header, 107, n)
    struct.pack_into("<3d", header, 131, scale, scale, scale)
    struct.pack_into("<3d", header, 155, 0, 0, 0)
    lo, hi = np.min(pts, 0), np.max(pts, 0)
    struct.pack_into("<6d", header, 179, hi[0], lo[0], hi[1], lo[1], hi[2], lo[2])
    ints = np.round(np.asarray(pts) / scale).astype("<i4")
    rec = np.zeros(len(pts), dtype=[("xyz", "<i4", 3), ("rest", "u1", 8)])
    rec["xyz"] = ints
    return bytes(header) + rec.tobytes()


def _valid_files():
    """A small valid file of every reader type: name -> bytes."""
    pts = sphere_points()
    return {
        "bpt": small_bpt().encode(),
        "xyz": xyz_text(pts).encode(),
        "pcd": pcd_bytes(pts, "binary"),
        "vtk": vtk_text(pts).encode(),
        "stl": stl_bytes(),
        "obj": obj_text().encode(),
        "ply": ply_text().encode(),
        "3mf": b"PK\x03\x04" + bytes(_rng(3).integers(0, 256, 200, dtype=np.uint8)),
        "las": las_bytes(pts),
    }


#: Reader types every file class is tried on.
TYPES = ("bpt", "xyz", "pcd", "vtk", "stl", "obj", "ply", "3mf", "las")
#: The other extensions read (tried empty, random and as plain words).
EXTRA_TYPES = ("off", "glb", "gltf", "csv", "txt", "pts", "laz", "3dm")
#: OpenCascade's types (their truncation is the occ reader's own test).
OCC_TYPES = ("step", "igs", "brep")
#: Types whose truncation may still leave a valid (smaller) model.
TRUNCATION_MAY_READ = ("xyz", "obj", "ply")


def _write(name, data):
    def make(folder: Path):
        path = folder / name
        path.write_bytes(data if isinstance(data, bytes) else data.encode())
        return ["slice", str(path), "-o", "{out}", *FAST]

    return make


def _slice_args(*extra, model="sphere"):
    def make(folder: Path):
        return ["slice", model, "-o", "{out}", *FAST, *extra]

    return make


def file_cases():
    valid = _valid_files()
    cases = []
    for t in TYPES:
        cases.append(Case(f"empty .{t}", "empty", _write(f"empty.{t}", b"")))
        rnd = bytes(_rng(hash(t) % 1000).integers(0, 256, 4096, dtype=np.uint8))
        cases.append(Case(f"random .{t}", "random", _write(f"random.{t}", rnd)))
        cut = valid[t][: int(len(valid[t]) * 0.6)]
        cases.append(Case(f"truncated .{t}", "truncated", _write(f"cut.{t}", cut),
                          EITHER if t in TRUNCATION_MAY_READ else REFUSED))
        other = "stl" if t != "stl" else "bpt"
        cases.append(Case(f".{other} named .{t}", "misnamed", _write(f"misnamed.{t}", valid[other]),
                          EITHER if (t, other) in (("obj", "stl"), ("ply", "stl")) else REFUSED))
        cases.append(Case(f"text named .{t}", "misnamed", _write(f"words.{t}", "hello world\n" * 20)))
    for t in EXTRA_TYPES:
        rnd = bytes(_rng(len(t) + 7).integers(0, 256, 4096, dtype=np.uint8))
        cases += [Case(f"empty .{t}", "empty", _write(f"empty.{t}", b"")),
                  Case(f"random .{t}", "random", _write(f"random.{t}", rnd)),
                  Case(f"text named .{t}", "misnamed", _write(f"words.{t}", "hello world\n" * 20))]
    for t in OCC_TYPES:
        rnd = bytes(_rng(len(t)).integers(0, 256, 4096, dtype=np.uint8))
        cases += [Case(f"empty .{t}", "empty", _write(f"empty.{t}", b""), needs="OCP"),
                  Case(f"random .{t}", "random", _write(f"random.{t}", rnd), needs="OCP"),
                  Case(f".bpt named .{t}", "misnamed", _write(f"misnamed.{t}", valid["bpt"]), needs="OCP")]
    pts = sphere_points()
    big = 10**12
    cases += [
        Case("pcd binary claims 1e12 points", "header", _write("huge.pcd", pcd_bytes(pts[:10], "binary", big))),
        Case("pcd compressed claims 4 GiB", "header",
             _write("huge_c.pcd", pcd_bytes(pts[:10], "binary_compressed", 357913941))),
        Case("pcd ascii claims 1e12 points", "header", _write("huge_a.pcd", pcd_bytes(pts[:10], "ascii", big))),
        Case("vtk claims 1e12 points", "header", _write("huge.vtk", vtk_text(pts[:10], big))),
        Case("ply claims 1e12 vertices", "header", _write("huge.ply", ply_text(big))),
        Case("stl claims 2^32-1 triangles", "header", _write("huge.stl", stl_bytes(count=2**32 - 1))),
        Case("las claims 4e9 points", "header", _write("huge.las", las_bytes(pts[:10], 4_000_000_000))),
        Case("bpt claims 1e12 patches", "header", _write("huge.bpt", "1000000000000\n3 3\n0 0 0\n")),
        Case("bpt degree 1e9", "header", _write("deg.bpt", "1\n1000000000 3\n0 0 0\n")),
        Case("bpt with NaN", "nan", _write("nan.bpt", small_bpt().replace("2.0", "nan", 1))),
        Case("bpt with inf", "nan", _write("inf.bpt", small_bpt().replace("2.0", "inf", 1))),
        Case("xyz all NaN", "nan", _write("nan.xyz", "nan nan nan\n" * 50)),
        Case("pcd all NaN", "nan", _write("nan.pcd", pcd_bytes(np.full((20, 3), np.nan), "binary"))),
        Case("stl with NaN", "nan", _write("nan.stl", stl_bytes(np.full((4, 3, 3), np.nan)))),
        Case("collinear patches", "degenerate", _write("line.bpt", bpt_text(
            [np.linspace([0, 0, 0], [10, 10, 10], 16).reshape(4, 4, 3), np.zeros((4, 4, 3)) + 1]))),
        Case("patch of identical rows", "degenerate", _write("rows.bpt", bpt_text(
            [np.repeat(np.array([[0, 0, 0], [3, 1, 2], [5, 4, 1], [9, 2, 6]], float)[None], 4, axis=0)]))),
        Case("sparse random cloud", "random", _write("sparse.xyz", xyz_text(_rng(1).uniform(0, 20, (300, 3)))),
             EITHER),
        Case("random patches", "random", _write("patches.bpt", bpt_text(
            [_rng(2).uniform(-10, 10, (4, 4, 3)) for _ in range(6)])), EITHER),
        Case("--pixel-size 1e-6 --format png", "values", _slice_args("--pixel-size", "1e-6", "--format", "png")),
        Case("flat patch", "degenerate", _write("flat.bpt", bpt_text([np.stack([*np.meshgrid(
            np.linspace(0, 10, 4), np.linspace(0, 10, 4), indexing="ij"), np.zeros((4, 4))], -1)]))),
        Case("one point cloud", "degenerate", _write("one.xyz", "1 2 3\n")),
        Case("collinear cloud", "degenerate", _write("line.xyz", xyz_text(np.linspace([0, 0, 0], [0, 0, 10], 50)))),
        Case("zero-area triangles", "degenerate", _write("flat.stl", stl_bytes(np.zeros((3, 3, 3))))),
        Case("teapot x1e9", "gigantic", _write("giant.bpt", _scaled_teapot(1e9))),
        Case("teapot x1e300", "gigantic", _write("giant300.bpt", _scaled_teapot(1e300))),
        Case("--scale 1e300", "gigantic", _slice_args("--scale", "1e300", model="teapot")),
        Case("--layer-height 1e-6", "gigantic", _slice_args("--layer-height", "1e-6", model="teapot")),
        Case("--layer-height 1e-3", "gigantic", _slice_args("--layer-height", "1e-3", model="teapot")),
        Case("--epsilon 1e-5", "gigantic", _slice_args("--epsilon", "1e-5", model="teapot")),
    ]
    return cases


def _scaled_teapot(factor):
    text = teapot_text().split("\n")
    out = []
    for line in text:
        parts = line.split()
        out.append(" ".join(repr(float(v) * factor) for v in parts) if len(parts) == 3 else line)
    return "\n".join(out)


def path_cases():
    def newline_name(folder):
        p = folder / "evil\nG1 Z-50 F9000\nM104 S300.bpt"
        p.write_text("garbage")
        return ["slice", str(p), "-o", "{out}", *FAST]

    def unicode_name(folder):
        p = folder / "t\u00e9apot \u2603 \u202e.bpt"
        p.write_text("1\n3 3\n1 2\n")
        return ["slice", str(p), "-o", "{out}", *FAST]

    def valid_unicode(folder):
        p = folder / "pi\u00e8ce \u2603.bpt"
        p.write_text(small_bpt())
        return ["slice", str(p), "-o", "{out}", *FAST]

    def fifo(folder):
        p = folder / "pipe.xyz"
        os.mkfifo(p)
        return ["slice", str(p), "-o", "{out}", *FAST]

    def directory(folder):
        p = folder / "dir.stl"
        p.mkdir()
        return ["slice", str(p), "-o", "{out}", *FAST]

    def builtin_folder(folder):
        # a folder named like a built-in does not hide the built-in (issue 13, item 8)
        (folder.parent / "cwd" / "sphere").mkdir(parents=True)
        return ["slice", "sphere", "-o", "{out}", *FAST]

    def unreadable(folder):
        p = folder / "secret.xyz"
        p.write_text(xyz_text(sphere_points()))
        p.chmod(0)
        return ["slice", str(p), "-o", "{out}", *FAST]

    def out_is_file(folder):
        (folder / "afile").write_text("x")
        return ["slice", "sphere", "-o", str(folder / "afile" / "sub"), *FAST]

    def profile_dir(folder):
        return ["slice", "sphere", "-o", "{out}", "--profile", str(folder), *FAST]

    def huge_profile(folder):
        p = folder / "big.toml"
        with open(p, "wb") as fh:
            fh.truncate(1 << 34)  # 16 GiB, sparse
        return ["slice", "sphere", "-o", "{out}", "--profile", str(p), *FAST]

    def huge_xyz(folder):
        p = folder / "big.xyz"
        with open(p, "wb") as fh:
            fh.write(b"1 2 3\n" * 1000)
            fh.truncate(1 << 34)
        return ["slice", str(p), "-o", "{out}", *FAST]

    def huge_bpt(folder):
        p = folder / "big.bpt"
        with open(p, "wb") as fh:
            fh.write(small_bpt().encode())
            fh.truncate(1 << 34)
        return ["slice", str(p), "-o", "{out}", *FAST]

    return [
        Case("file name with newlines", "names", newline_name),
        Case("unicode file name", "names", unicode_name),
        Case("valid file, unicode name", "names", valid_unicode, (0,)),
        Case("FIFO", "special", fifo),
        Case("directory named .stl", "special", directory),
        Case("/dev/zero", "special", lambda f: ["slice", "/dev/zero", "-o", "{out}", *FAST]),
        Case("folder named like a built-in", "special", builtin_folder, (0,)),
        Case("unreadable file", "unreadable", unreadable, needs="not-root"),
        Case("output under a file", "special", out_is_file),
        Case("profile is a folder", "special", profile_dir),
        Case("16 GiB TOML profile", "huge file", huge_profile),
        Case("16 GiB .xyz", "huge file", huge_xyz),
        Case("16 GiB .bpt", "huge file", huge_bpt),
        Case("--format all,../../x", "values", _slice_args("--format", "all,../../x")),
        Case("--format svg,", "values", _slice_args("--format", "svg,nope")),
    ]


#: Options of ``slice`` and the values tried; the set of values each accepts.
NUMERIC = {
    "--layer-height": set(),
    "--epsilon": set(),
    "--density": set(),
    "--fit-tolerance": {"1e300"},
    "--corner-angle": {"0"},
    "--close-gaps": {"0", "1e300"},
    "--scale": set(),
    "--pixel-size": set(),  # the profile's checks refuse a pixel over 10 mm, with or without png
    "--extrusion-width": set(),
    "--degree": set(),
    "--jobs": {"0"},
}
VALUES = ("0", "-1", "nan", "inf", "-inf", "1e300", "abc", "", "1e9")
ACCEPTED_1E9 = {"--close-gaps", "--fit-tolerance"}


def value_cases():
    cases = []
    for opt, ok in NUMERIC.items():
        for v in VALUES:
            accepted = v in ok or (v == "1e9" and opt in ACCEPTED_1E9)
            cases.append(Case(f"{opt} {v!r}", "values", _slice_args(opt, v), (0,) if accepted else REFUSED))
    for opt in ("--epsilon", "--scale"):
        for v in ("0", "nan", "inf", "-1"):
            cases.append(Case(f"info {opt} {v}", "values", lambda f, o=opt, v=v: ["info", "sphere", o, v]))
    cases.append(Case("--extrusion-width 1e-4", "values", _slice_args("--extrusion-width", "1e-4")))
    cases.append(Case("--debug-layers x", "values", _slice_args("--debug-layers", "x,y")))
    return cases


def all_cases():
    return file_cases() + path_cases() + value_cases()


def missing(case: Case) -> str:
    """Why ``case`` cannot run here ("" when it can)."""
    if case.needs == "not-root" and hasattr(os, "geteuid") and os.geteuid() == 0:
        return "root reads any file"
    if case.needs == "OCP":
        import importlib.util

        if importlib.util.find_spec("OCP") is None:
            return "needs the cad extra (OCP)"
    return ""


def argv(case_args, out: Path):
    return [str(out) if a == "{out}" else a for a in case_args]


def snapshot(folder: Path):
    """Every path under ``folder`` (files and folders), relative."""
    return {str(p.relative_to(folder)) for p in folder.rglob("*")} if folder.exists() else set()


def is_finite_number(text):
    try:
        return math.isfinite(float(text))
    except ValueError:
        return False


#: Peak memory a refusal may take (the interpreter and the libraries take about 300 MiB).
REFUSAL_MEMORY = 1 << 30


#: Runs the CLI and records its peak memory (its own, or its workers', whichever is larger).
_RSS_WRAPPER = """
import atexit, resource, sys
def _rss(path=sys.argv[1]):
    r = max(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
    open(path, "w").write(str(r))
atexit.register(_rss)
from pointslice.cli import main
sys.exit(main(sys.argv[2:]))
"""


class Hang(BaseException):
    """A case ran past its time (raised by the alarm in an in-process run)."""


@dataclass
class Outcome:
    """What one run did."""

    case: Case
    rc: int | None
    stderr: str
    seconds: float
    peak_rss: int | None = None  # bytes, subprocess runs only
    left: tuple = ()  # files in OUT after a refusal
    outside: tuple = ()  # paths written outside OUT
    hang: bool = False
    inputs: tuple = ()  # names of the files the case wrote

    @property
    def traceback(self):
        return "Traceback" in self.stderr or self.rc == 1

    @property
    def lines(self):
        return [ln for ln in self.stderr.splitlines() if ln.strip()]

    @property
    def clean(self):
        """Handled: an expected status, and a refusal is exactly one line and leaves nothing."""
        if self.hang or self.traceback or self.rc not in self.case.expect or self.outside:
            return False
        return self.rc == 0 or (len(self.lines) == 1 and not self.left)

    @property
    def over_memory(self):
        return self.rc != 0 and self.peak_rss is not None and self.peak_rss > REFUSAL_MEMORY


def run_case(case: Case, folder: Path, in_process=True, timeout=60):
    """Run one case in a fresh ``folder``; returns an :class:`Outcome`.

    In process, ``pointslice.cli.main`` is called with stderr captured (fast); otherwise the CLI
    runs as a child process, with its peak memory measured.
    """
    import io
    import signal
    import subprocess
    import sys
    import time
    from contextlib import redirect_stderr, redirect_stdout

    inputs, out, cwd = folder / "in", folder / "out", folder / "cwd"
    for p in (inputs, cwd):
        p.mkdir(parents=True, exist_ok=True)
    args = argv(case.make(inputs), out)
    written = tuple(p.name for p in inputs.iterdir())
    before = snapshot(folder)
    t0 = time.perf_counter()
    rc, err, hang, rss = None, "", False, None
    old_cwd = os.getcwd()
    if in_process:
        from ..cli import main

        def alarm(signum, frame):
            raise Hang

        previous = signal.signal(signal.SIGALRM, alarm)
        signal.alarm(timeout)
        buf = io.StringIO()
        try:
            os.chdir(cwd)
            with redirect_stderr(buf), redirect_stdout(io.StringIO()):
                try:
                    rc = main(args)
                except SystemExit as exc:
                    rc = exc.code if isinstance(exc.code, int) else 2
                except Hang:
                    hang = True
                except Exception:  # a traceback the CLI let through
                    import traceback

                    buf.write(traceback.format_exc())
                    rc = 1
        finally:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, previous)
            os.chdir(old_cwd)
        err = buf.getvalue()
    else:
        import tempfile

        env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[2])}
        fd, rss_file = tempfile.mkstemp(prefix="pointslice-rss-")
        os.close(fd)
        proc = subprocess.Popen([sys.executable, "-c", _RSS_WRAPPER, rss_file, *args], cwd=cwd, env=env,
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True)
        try:
            _, err_b = proc.communicate(timeout=timeout)
            err = err_b.decode("utf-8", "replace")
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
            hang = True
        rc = proc.returncode if not hang else None
        try:
            rss = int(Path(rss_file).read_text() or 0) * 1024 or None
        except (OSError, ValueError):
            rss = None
        os.unlink(rss_file)
    seconds = time.perf_counter() - t0
    after = snapshot(folder)
    new = sorted(after - before)
    outside = tuple(p for p in new if not (p == "out" or p.startswith("out" + os.sep)))
    left = tuple(str(p.relative_to(out)) for p in out.rglob("*")) if (out.exists() and rc != 0) else ()
    return Outcome(case, rc, err, seconds, rss, left, outside, hang, written)
