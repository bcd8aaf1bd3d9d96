"""Stage 1: models as rational B-spline surfaces, from built-in shapes or files."""

from __future__ import annotations

from pathlib import Path

from ..errors import ModelError
from .builtin import BUILTINS, cylinder, read_bpt, revolve, sphere, teapot, torus
from .model import Model
from .surface import Surface, basis_matrix


def _read_bpt_file(path: Path) -> Model:
    return Model(read_bpt(path.read_text(errors="replace"), str(path)), source=str(path))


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

#: Millimetres per unit.
UNITS = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "in": 25.4, "ft": 304.8, "um": 0.001}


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
    if isinstance(source, Model):
        model = source
    else:
        name = "teapot" if source is None else str(source)
        if name.lower() in BUILTINS and not Path(name).exists():
            model = BUILTINS[name.lower()]()
        else:
            path = Path(name)
            ext = path.suffix.lower()
            if ext not in READERS:
                if not path.suffix and not path.exists():
                    raise ModelError(
                        f"{name}: not a built-in model (built-ins: {', '.join(BUILTINS)})"
                    )
                raise ModelError(
                    f"{name}: unknown file type {ext or '(none)'!r}; "
                    f"supported: {', '.join(sorted(READERS))}"
                )
            if not path.is_file():
                raise ModelError(f"{name}: no such file")
            model = READERS[ext](path)
    if not scale > 0:
        raise ModelError(f"--scale must be positive, got {scale}")
    if units is not None:
        if units not in UNITS:
            raise ModelError(f"--units: {units!r} is not one of {', '.join(UNITS)}")
        scale *= UNITS[units]
    elif model.units != "mm":
        scale *= UNITS[model.units]
    if scale != 1.0:
        model = model.transformed(scale=scale)
    from dataclasses import replace

    model = replace(model, units="mm") if model.units != "mm" else model
    return model.on_build_plate(center=center)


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
    "revolve",
    "sphere",
    "teapot",
    "torus",
]
