"""Compact meshes for meshcat exports: a robot's mesh files as small binary triangle meshes.

A mesh file is embedded in a scene as it is by Pinocchio's visualiser — a Collada file is
XML text, the Panda's eleven visual meshes 10.6 MB, 15 MB once base64-encoded in the HTML
export. :func:`compact_mesh` instead takes the triangles the model loaded (coal's
``BVHModel``), merges the vertices that fall into one cubic cell of side ``cell``
(vertex clustering: each cell's vertices become their mean, and the triangles that
collapse are dropped), and sends positions (``float32``), unit normals (``int8``,
normalised) and indices (``uint16`` when they fit) as binary arrays: the Panda's visuals
in 1 MB at ``cell`` = 4 mm. A mesh keeps one colour, its geometry object's ``meshColor``
(a Collada file's own materials are not read).
"""

from __future__ import annotations

from typing import Any

import meshcat.geometry as mg
import numpy as np
import pinocchio as pin
import umsgpack

from cbopt.checks import FloatArray

#: msgpack extension codes of the typed arrays meshcat's viewer unpacks.
_EXT = {np.dtype(np.int8): 0x11, np.dtype(np.uint16): 0x14, np.dtype(np.uint32): 0x16,
        np.dtype(np.float32): 0x17}  # fmt: skip
_TYPED = {0x11: "Int8Array", 0x14: "Uint16Array", 0x16: "Uint32Array", 0x17: "Float32Array"}


class CompactMesh(mg.Geometry):
    """A triangle mesh with per-vertex normals, lowered as binary typed arrays.

    ``vertices`` ``(n, 3)`` in metres, ``triangles`` ``(m, 3)`` indices into them
    (counter-clockwise seen from outside), ``normals`` ``(n, 3)`` unit vectors.
    """

    def __init__(self, vertices: FloatArray, triangles: np.ndarray, normals: FloatArray) -> None:
        super().__init__()
        self.vertices = np.ascontiguousarray(vertices, dtype=np.float32)
        index = np.uint16 if len(vertices) <= np.iinfo(np.uint16).max else np.uint32
        self.triangles = np.ascontiguousarray(triangles, dtype=index)
        self.normals = np.ascontiguousarray(np.round(127 * normals), dtype=np.int8)

    @property
    def n_triangles(self) -> int:
        return len(self.triangles)

    def lower(self, object_data: Any) -> dict:
        return {
            "uuid": self.uuid,
            "type": "BufferGeometry",
            "data": {
                "attributes": {
                    "position": _typed(self.vertices, 3),
                    "normal": _typed(self.normals, 3, normalized=True),
                },
                "index": _typed(self.triangles.ravel(), 1),
            },
        }


def _typed(array: np.ndarray, item_size: int, *, normalized: bool = False) -> dict:
    code = _EXT[array.dtype]
    return {"itemSize": item_size, "type": _TYPED[code], "normalized": normalized,
            "array": umsgpack.Ext(code, array.tobytes())}  # fmt: skip


def cluster_vertices(
    vertices: FloatArray, triangles: np.ndarray, cell: float
) -> tuple[FloatArray, np.ndarray]:
    """Vertex clustering: the vertices in each cube of side ``cell`` (m) of a grid become
    their mean — those whose normals (:func:`vertex_normals`) point the same way, along the
    same one of the six half-axes: the two faces of a wall thinner than a cell stay apart;
    triangles left with two corners in one cluster, and repeated triangles, are dropped.
    Returns ``(vertices, triangles)`` of the simplified mesh (orientation kept)."""
    normals = vertex_normals(vertices, triangles)
    axis = np.argmax(np.abs(normals), axis=1)
    facing = 2 * axis + (normals[np.arange(len(normals)), axis] > 0)
    cells = np.column_stack([np.floor(vertices / cell).astype(np.int64), facing])
    _, owner, counts = np.unique(cells, axis=0, return_inverse=True, return_counts=True)
    owner = owner.ravel()
    merged = np.zeros((counts.size, 3))
    np.add.at(merged, owner, vertices)
    merged /= counts[:, None]
    tri = owner[triangles]
    tri = tri[(tri[:, 0] != tri[:, 1]) & (tri[:, 1] != tri[:, 2]) & (tri[:, 0] != tri[:, 2])]
    _, first = np.unique(np.sort(tri, axis=1), axis=0, return_index=True)
    tri = tri[np.sort(first)]
    used = np.unique(tri)
    index = np.zeros(counts.size, dtype=np.int64)
    index[used] = np.arange(used.size)
    return merged[used], index[tri]


def vertex_normals(vertices: FloatArray, triangles: np.ndarray) -> FloatArray:
    """Area-weighted unit normals at the vertices (``(0, 0, 1)`` where none is defined)."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    face = np.cross(b - a, c - a)  # length: twice the triangle's area
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, triangles[:, k], face)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.where(length > 0, normals / np.where(length > 0, length, 1.0), [0.0, 0.0, 1.0])


def compact_mesh(geometry_object: pin.GeometryObject, cell: float) -> CompactMesh:
    """The mesh a model loaded from ``geometry_object.meshPath``, simplified with ``cell``
    (m; see the module docstring), in the file's own units: coal scaled the vertices by the
    object's ``meshScale``, which Pinocchio's visualiser applies again in each placement.
    One compact mesh per file, size of the scale and cell is made per process: scenes
    share it, and so do a robot's left and right links (one mesh, mirrored by its scale)."""
    scale = np.asarray(geometry_object.meshScale, dtype=float)
    key = (geometry_object.meshPath, tuple(np.abs(scale).tolist()), float(cell))
    if key not in _MADE:
        geometry = geometry_object.geometry
        vertices = np.asarray(geometry.vertices(), dtype=float)
        corners = (geometry.tri_indices(k) for k in range(geometry.num_tris))
        triangles = np.array([(c[0], c[1], c[2]) for c in corners], dtype=np.int64)
        merged, kept = cluster_vertices(vertices, triangles.reshape(-1, 3), cell)
        merged = merged / scale
        _MADE[key] = CompactMesh(merged, kept, vertex_normals(merged, kept))
    return _MADE[key]


#: The compact meshes made so far, by (mesh file, |scale|, cell).
_MADE: dict[tuple[str, tuple[float, ...], float], CompactMesh] = {}
