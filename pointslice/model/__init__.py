"""Stage 1: models as rational B-spline surfaces, from built-in shapes or files."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..basis import basis_matrix
from ..errors import ModelError, ParameterError
from .builtin import BUILTINS, cylinder, read_bpt, read_bpt_file, revolve, sphere, teapot, torus
from .model import Model
from .surface import Surface


def _read_bpt_file(path: Path) -> Model:
    from ..api import available_memory

    return Model(read_bpt_file(path, available=available_memory()), source=str(path))


def _read_occ_file(path: Path) -> Model:
    from .occ import read_occ

    return read_occ(path)


def _read_mesh_file(path: Path) -> Model:
    from .mesh import read_mesh

    return read_mesh(path)


def _read_cloud_file(path: Path) -> Model:
    from .mesh import read_cloud

    return read_cloud(path)


def _read_3dm_file(path: Path) -> Model:
    from .rhino import read_3dm

    return read_3dm(path)


#: Readers keyed by lower-case file extension.
READERS = {".bpt": _read_bpt_file, ".3dm": _read_3dm_file}
READERS.update({ext: _read_occ_file for ext in (".step", ".stp", ".iges", ".igs", ".brep", ".brp", ".rle")})
READERS.update({ext: _read_mesh_file for ext in (".stl", ".obj", ".ply", ".3mf", ".off", ".glb", ".gltf")})
READERS.update({ext: _read_cloud_file for ext in (".xyz", ".csv", ".txt", ".pts", ".pcd", ".vtk", ".las", ".laz")})

#: Largest model, mm (1000 km): far beyond any printer (a larger one is refused by the work
#: estimate, with the figures, unless it is larger than this).
MAX_EXTENT = 1e12
#: A surface whose control net's area is below this share of its extent squared is a curve.
DEGENERATE_RTOL = 1e-12

from ..units import UNITS  # noqa: E402  (millimetres per unit; numpy-free for the CLI)


def load_model(source=None, scale=1.0, center=False, units=None) -> Model:
    """Read a model and place it on the build plate (lowest point at z = 0).

    Parameters
    ----------
    source : str or Path or Model, optional
        A built-in name (``teapot``, ``sphere``, ``torus``, ``cylinder``), a file path, or a
        model already built. Default: the teapot.
    scale : float
        Multiplies the source coordinates (after the built-in's own scale).
    center : bool
        Also centre the model on x = y = 0.
    units : {"mm", "cm", "m", "in", "ft", "um"}, optional
        The unit of the coordinates as read, in place of the one the reader assumed (the
        file's own for .3dm; millimetres for everything else, STEP and IGES having been
        converted to millimetres by OpenCascade already).
    """
    from ..params import real

    scale = real("scale", scale, low=0.0)
    if units is not None and units not in UNITS:
        raise ParameterError(f"units: {units!r} is not one of {', '.join(UNITS)}")
    model = source if isinstance(source, Model) else _read(source)
    if units is not None:
        scale *= UNITS[units]
    elif model.units != "mm":
        scale *= UNITS[model.units]
    model = _drop_degenerate(model)
    if scale != 1.0:
        try:
            with np.errstate(over="ignore", invalid="ignore"):
                model = model.transformed(scale=scale)
        except ModelError:
            raise ModelError(f"{model.source or 'model'}: coordinates overflow at scale {scale:g} "
                             f"(not finite once scaled)") from None
    from dataclasses import replace

    model = replace(model, units="mm") if model.units != "mm" else model
    _check_extent(model, scale)
    return model.on_build_plate(center=center)


def _read(source) -> Model:
    """A built-in by name (unless a file of that name exists), or a file by its extension."""
    name = "teapot" if source is None else str(source)
    path = Path(name)
    if name.lower() in BUILTINS and not path.is_file():
        return BUILTINS[name.lower()]()
    ext = path.suffix.lower()
    if path.exists() and not path.is_file():
        kind = "a folder" if path.is_dir() else "not a regular file (a device, FIFO or socket)"
        raise ModelError(f"{name}: is {kind}, not a model file")
    if ext not in READERS:
        if not path.suffix and not path.exists():
            raise ModelError(f"{name}: not a built-in model (built-ins: {', '.join(BUILTINS)})")
        raise ModelError(
            f"{name}: unknown file type {ext or '(none)'!r}; supported: {', '.join(sorted(READERS))}"
        )
    if not path.exists():
        raise ModelError(f"{name}: no such file")
    if path.stat().st_size == 0:
        raise ModelError(f"{name}: the file is empty")
    return READERS[ext](path)


def _degenerate(surface) -> bool:
    """True for a surface of zero area: its control points on one line, or (non-rational) every
    quad of its control net with parallel diagonals (every row the same curve, say).

    Weights that vary along a collapsed direction can still sweep an area, so a rational
    surface must be collinear to count.
    """
    cp = surface.control
    tiny = np.finfo(float).tiny
    flat = cp.reshape(-1, 3)
    sv = np.linalg.svd(flat - flat.mean(axis=0), compute_uv=False)
    if sv[1] <= DEGENERATE_RTOL * max(sv[0], tiny):
        return True
    if surface.is_rational:
        return False
    d1 = cp[1:, 1:] - cp[:-1, :-1]
    d2 = cp[:-1, 1:] - cp[1:, :-1]
    area = np.linalg.norm(np.cross(d1, d2), axis=-1).sum()
    return bool(area <= DEGENERATE_RTOL * max(sv[0] ** 2, tiny))


def _drop_degenerate(model: Model) -> Model:
    """Surfaces of zero area carry nothing to slice (and would trace zero-size contours): drop
    them with a note, and refuse a model that has nothing else."""
    if not model.surfaces:
        return model
    bad = [_degenerate(s) for s in model.surfaces]
    if not any(bad):
        return model
    name = model.source or "model"
    if all(bad) and model.triangles is None and model.points is None:
        raise ModelError(f"{name}: every surface has zero area (control nets collapsed to curves or points)")
    from dataclasses import replace

    keep = tuple(s for s, b in zip(model.surfaces, bad) if not b)
    return replace(model, surfaces=keep,
                   notes=(*model.notes, f"{name}: dropped {sum(bad)} surface(s) of zero area"))


def _check_extent(model: Model, scale):
    """Refuse coordinates that overflowed or a model no printer could hold, before any sampling."""
    # the control hull holds every surface: cheap, and enough for a bound
    parts = [s.control.reshape(-1, 3) for s in model.surfaces]
    parts += [a.reshape(-1, 3) for a in (model.triangles, model.points) if a is not None]
    every = np.concatenate(parts)
    with np.errstate(over="ignore", invalid="ignore"):
        box = np.stack([every.min(axis=0), every.max(axis=0)])
        size = box[1] - box[0]
    name = model.source or "model"
    if not (np.all(np.isfinite(box)) and np.all(np.isfinite(size))):
        raise ModelError(f"{name}: coordinates overflow at scale {scale:g} (not finite once scaled)")
    if size.max() > MAX_EXTENT:
        raise ModelError(f"{name}: {size.max():.3g} mm across at scale {scale:g}, larger than "
                         f"{MAX_EXTENT:.0e} mm: check --scale and --units")


__all__ = [
    "UNITS",
    "BUILTINS",
    "READERS",
    "Model",
    "Surface",
    "basis_matrix",
    "cylinder",
    "load_model",
    "read_bpt",
    "read_bpt_file",
    "revolve",
    "sphere",
    "teapot",
    "torus",
]
