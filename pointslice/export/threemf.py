"""3MF slice stack (the 3MF Slice Extension 1.0, namespace ``slice/2015/07``).

``layers.3mf`` is an OPC package (``[Content_Types].xml``, ``_rels/.rels``,
``3D/3dmodel.model``) whose model holds one ``<s:slicestack>`` with a ``<s:slice>`` per layer
and one object that references it. Each slice covers the slab from the previous slice's top
to its own ``ztop``: the slicing plane of a layer lies in the middle of its slab
(``z = zbottom + (i + 1/2) h``), so ``ztop = z + h / 2`` and ``zbottom`` is the model's
bottom. Closed rings become closed polygons, outers counter-clockwise and holes clockwise, so
that the spec's positive fill rule (winding number > 0) fills exactly the layer's regions;
open contours are left out (a ``model`` object's polygons must all be closed) and are in
``layers.json``. The core specification requires every object to have a mesh: it is the
model's bounding box, marked ``s:meshresolution="lowres"`` (so the slice extension is listed
in ``requiredextensions``, as the spec demands).
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np

from ..errors import PointsliceError
from .atomic import atomic_write
from .common import layers_done, rings
from .raster import map_layers
from .text import format_rows, safe_xml

CORE_NS = "http://schemas.microsoft.com/3dmanufacturing/core/2015/02"
SLICE_NS = "http://schemas.microsoft.com/3dmanufacturing/slice/2015/07"
MODEL_REL = "http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"
MODEL_PATH = "3D/3dmodel.model"
SLICESTACK_ID = 1
OBJECT_ID = 2

CONTENT_TYPES = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types">'
    '<Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/>'
    '<Default Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/>'
    "</Types>\n"
)
RELS = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships">'
    f'<Relationship Target="/{MODEL_PATH}" Id="rel0" Type="{MODEL_REL}"/>'
    "</Relationships>\n"
)

#: Outward (counter-clockwise seen from outside) triangles of a box whose corner k has
#: x = bit 0, y = bit 1, z = bit 2 of k.
BOX_TRIANGLES = np.array([
    [0, 2, 3], [0, 3, 1],  # bottom, z = 0, normal -z
    [4, 5, 7], [4, 7, 6],  # top, normal +z
    [0, 1, 5], [0, 5, 4],  # y = 0, normal -y
    [2, 6, 7], [2, 7, 3],  # y = 1, normal +y
    [0, 4, 6], [0, 6, 2],  # x = 0, normal -x
    [1, 3, 7], [1, 7, 5],  # x = 1, normal +x
])


def _num(v):
    """A coordinate as ST_Number (no exponent, no nan)."""
    return f"{v:.6f}"


def slice_tops(result):
    """(n,) float64: the top of each layer's slab, ``z + h / 2`` (with adaptive or snapped
    layers, each layer's own top: ``zbottom`` plus the thicknesses below).

    Raises
    ------
    PointsliceError
        If the tops do not increase strictly (the spec requires it).
    """
    z = np.array([layer.z for layer in result.layers], float)
    plan = getattr(result, "layer_plan", None)  # adaptive or snapped: each layer's own slab top
    tops = z + result.params.layer_height / 2 if plan is None else np.asarray(plan.top, float)[[layer.index for layer in result.layers]]
    if len(tops) and (not np.all(np.isfinite(tops)) or np.any(np.diff(tops) <= 0)):
        raise PointsliceError("3mf: layer tops do not increase strictly; cannot write a slice stack")
    return tops


def _slice_xml(result, layer, ztop):
    """One ``<s:slice>``, UTF-8: every closed ring as a closed polygon over this slice's
    vertices (the numbers formatted a whole array at once by :func:`.text.format_rows`: the
    same text as a %-format over the slice's Python floats, 5x faster)."""
    closed = [r.points for r in rings(result, layer) if r.role != "open"]
    if not closed:  # a void slice still states its height
        return f'<s:slice ztop="{_num(ztop)}"/>'.encode()
    pts = np.vstack(closed)
    out = [f'<s:slice ztop="{_num(ztop)}"><s:vertices>'.encode(),
           format_rows([b'<s:vertex x="', b'" y="', b'"/>'], pts, (6, 6)),
           b"</s:vertices>"]
    start = 0
    for p in closed:
        n = len(p)
        v2 = np.r_[start + 1: start + n, start]  # round the ring, back to its first vertex
        out += [b'<s:polygon startv="%d">' % start, format_rows([b'<s:segment v2="', b'"/>'], v2[:, None], (0,)),
                b"</s:polygon>"]
        start += n
    out.append(b"</s:slice>")
    return b"".join(out)


def _box_mesh(bbox):
    """The low-resolution mesh: the model's bounding box, 8 vertices and 12 triangles."""
    corners = [(bbox[k & 1, 0], bbox[(k >> 1) & 1, 1], bbox[(k >> 2) & 1, 2]) for k in range(8)]
    verts = "".join(f'<vertex x="{_num(x)}" y="{_num(y)}" z="{_num(z)}"/>' for x, y, z in corners)
    tris = "".join(f'<triangle v1="{a}" v2="{b}" v3="{c}"/>' for a, b, c in BOX_TRIANGLES.tolist())
    return f"<mesh><vertices>{verts}</vertices><triangles>{tris}</triangles></mesh>"


def model_xml(result):
    """The text of ``3D/3dmodel.model``, UTF-8."""
    return b"".join(model_stream(result))


def model_stream(result):
    """:func:`model_xml` in pieces (the head, each slice and the newline after it, the tail)
    as they are made: the slices on a thread per core (their numbers are formatted without
    the GIL), in order, so the zip deflates one (zlib releases the GIL too) while the next
    are made, and the whole text is never held."""
    tops = slice_tops(result)
    name = safe_xml(Path(result.model.source).stem or "part")
    yield (
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        f'<model unit="millimeter" xml:lang="en-US" xmlns="{CORE_NS}" xmlns:s="{SLICE_NS}" '
        'requiredextensions="s">\n'
        '<metadata name="Application">pointslice</metadata>\n'
        f'<metadata name="Title">{name}</metadata>\n'
        "<resources>\n"
        f'<s:slicestack id="{SLICESTACK_ID}" zbottom="{_num(result.bbox[0, 2])}">\n'
    ).encode()
    n = len(result.layers)
    made = map_layers(lambda k: _slice_xml(result, result.layers[k], tops[k]), range(n))
    for k, xml in enumerate(made):
        if k:
            yield b"\n"
        yield xml
        layers_done(k + 1, n)  # here: the driver's context is this thread's
    yield (
        "\n</s:slicestack>\n"
        f'<object id="{OBJECT_ID}" type="model" name="{name}" s:slicestackid="{SLICESTACK_ID}" '
        f's:meshresolution="lowres">{_box_mesh(result.bbox)}</object>\n'
        "</resources>\n"
        f'<build><item objectid="{OBJECT_ID}"/></build>\n'
        "</model>\n"
    ).encode()


class _Zip64(Exception):
    """The model's text came out too long for a zip entry without Zip64 extensions."""


def write_3mf(result, outdir, options):
    """Write ``layers.3mf``; returns [path]. The model is deflated as it is made; its entry
    uses Zip64 where its text is over 1/1.05 of the Zip64 limit (what ``writestr`` would
    choose from the size), found out at its end and then written again with it."""
    path = Path(outdir) / "layers.3mf"
    slice_tops(result)  # a refusal before any file is opened
    try:
        _write(path, result, False)
    except _Zip64:
        _write(path, result, True)
    return [path]


def _write(path, result, zip64):
    # an error while the model is made leaves nothing (atomic_write)
    with atomic_write(path, "wb") as fh, zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as zf:
        # deflate level 1: on the propeller's 15 MB of XML 0.10 s against level 6's 0.37 s,
        # for a file 13% larger
        zf.writestr("[Content_Types].xml", CONTENT_TYPES)
        zf.writestr("_rels/.rels", RELS)
        size = 0
        try:
            with zf.open(MODEL_PATH, "w", force_zip64=zip64) as dest:
                for p in model_stream(result):
                    dest.write(p)
                    size += len(p)
        except RuntimeError as exc:  # zipfile's "File size too large" without Zip64
            if zip64:
                raise
            raise _Zip64 from exc
        if not zip64 and size * 1.05 > zipfile.ZIP64_LIMIT:
            raise _Zip64
