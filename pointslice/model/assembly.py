"""Which body (a solid, or a closed shell outside any solid) each face of an OpenCascade shape
bounds.

An assembly's layer is the union of each body's own section (:mod:`pointslice.slicing.bodies`):
read as one cloud, the walls of a chamber that several touching solids enclose join the outer
walls into one curve, and the chamber would be printed solid. Only what encloses material
alone is a body: an open shell or a free face may be one wall of a hollow (the inner wall of a
neck), whose section unioned as a region of its own would fill the hollow; those faces are
sliced together, as a model of one body is.
"""

from __future__ import annotations

#: body of the faces that belong to no solid and no closed shell
LOOSE = -1


def _map(shape, kind):
    """The distinct sub-shapes of ``kind`` (orientation ignored), as an indexed map."""
    from OCP.collections import IndexedMap_TopoDS_Shape_TopTools_ShapeMapHasher as IndexedMap
    from OCP.TopExp import TopExp

    m = IndexedMap()
    TopExp.MapShapes_s(shape, kind, m)
    return m


def _walk(shape, kind, avoid=None):
    from OCP.TopExp import TopExp_Explorer

    ex = TopExp_Explorer(shape, kind) if avoid is None else TopExp_Explorer(shape, kind, avoid)
    while ex.More():
        yield ex.Current()
        ex.Next()


def face_bodies(shape):
    """The body of every face, in the order ``TopExp_Explorer(shape, TopAbs_FACE)`` visits them.

    Bodies are numbered 0, 1, ... over the solids, then the closed shells that lie in no solid
    (``BRep_Tool.IsClosed``: every edge shared by two faces); the other faces are LOOSE (-1),
    sliced together. Everything is body 0 where there are fewer than two bodies (one solid with
    stray faces is sliced as before). A face shared by two solids (a split assembly whose
    pieces share their cut faces) is visited once per solid and given to each in turn, so each
    body keeps all its walls.

    Returns
    -------
    list of int
    """
    from OCP.BRep import BRep_Tool
    from OCP.TopAbs import TopAbs_FACE, TopAbs_SHELL, TopAbs_SOLID

    faces = _map(shape, TopAbs_FACE)
    owners = [[] for _ in range(faces.Extent())]
    shells = [s for s in _walk(shape, TopAbs_SHELL, TopAbs_SOLID) if BRep_Tool.IsClosed_s(s)]
    containers = list(_walk(shape, TopAbs_SOLID)) + shells
    for body, c in enumerate(containers):
        own = _map(c, TopAbs_FACE)
        for j in range(1, own.Extent() + 1):
            owners[faces.FindIndex(own.FindKey(j)) - 1].append(body)
    seen = [0] * len(owners)
    out = []
    for f in _walk(shape, TopAbs_FACE):
        i = faces.FindIndex(f) - 1
        mine = owners[i]
        out.append(mine[seen[i] % len(mine)] if mine else LOOSE)
        seen[i] += 1
    if len(containers) < 2:
        return [0] * len(out)  # one body (stray faces with it, as before), or none
    return out


__all__ = ["face_bodies"]
