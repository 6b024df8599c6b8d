"""Shared helpers of the scene tests: an independent check of glTF tangents against UVs."""

import numpy as np


def triangle_dpdu(pos, uv, tri):
    """dP/du and dP/dv of each triangle, solved directly from its edges (not takigi code)."""
    p0, p1, p2 = pos[tri[:, 0]], pos[tri[:, 1]], pos[tri[:, 2]]
    t0, t1, t2 = uv[tri[:, 0]], uv[tri[:, 1]], uv[tri[:, 2]]
    E = np.stack([p1 - p0, p2 - p0], axis=1)            # (T, 2, 3)
    D = np.stack([t1 - t0, t2 - t0], axis=1)            # (T, 2, 2): rows (du, dv)
    det = np.linalg.det(D)
    ok = np.abs(det) > 1e-12
    inv = np.linalg.inv(np.where(ok[:, None, None], D, np.eye(2)))
    G = inv @ E                                          # rows: dP/du, dP/dv
    return G[:, 0], G[:, 1], ok


def tangent_agreement(pos, nrm, uv, tan, tri):
    """(cosines between the interpolated TANGENT and dP/du per triangle, handedness agreement)."""
    dpdu, dpdv, ok = triangle_dpdu(pos, uv, tri)
    t = tan[tri][:, :, :3].mean(axis=1)
    n = nrm[tri].mean(axis=1)
    w = np.sign(tan[tri][:, :, 3].mean(axis=1))
    du = dpdu - n * np.sum(n * dpdu, axis=1, keepdims=True) / np.sum(n * n, axis=1, keepdims=True)
    cos = np.sum(t * du, axis=1) / (np.linalg.norm(t, axis=1) * np.linalg.norm(du, axis=1) + 1e-30)
    b = w[:, None] * np.cross(n, t)
    hand = np.sign(np.sum(b * dpdv, axis=1)) == 1
    return cos[ok], hand[ok]


def gltf_primitive_arrays(path, node_name):
    """POSITION, NORMAL, TEXCOORD_0, TANGENT, indices of every primitive of a node, read with pygltflib."""
    import pygltflib

    g = pygltflib.GLTF2().load(str(path))
    blob = g.binary_blob()
    sizes = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}
    dtypes = {5126: np.float32, 5125: np.uint32, 5123: np.uint16, 5121: np.uint8}

    def acc(i):
        a = g.accessors[i]
        v = g.bufferViews[a.bufferView]
        off = (v.byteOffset or 0) + (a.byteOffset or 0)
        dt = dtypes[a.componentType]
        n = a.count * sizes[a.type]
        return np.frombuffer(blob, dtype=dt, count=n, offset=off).reshape(a.count, -1)

    node = next(n for n in g.nodes if n.name == node_name)
    out = []
    for prim in g.meshes[node.mesh].primitives:
        at = prim.attributes
        out.append({"POSITION": acc(at.POSITION).astype(np.float64), "NORMAL": acc(at.NORMAL).astype(np.float64),
                    "TEXCOORD_0": None if at.TEXCOORD_0 is None else acc(at.TEXCOORD_0).astype(np.float64),
                    "TANGENT": None if at.TANGENT is None else acc(at.TANGENT).astype(np.float64),
                    "JOINTS_0": None if at.JOINTS_0 is None else acc(at.JOINTS_0),
                    "WEIGHTS_0": None if at.WEIGHTS_0 is None else acc(at.WEIGHTS_0),
                    "indices": acc(prim.indices).reshape(-1, 3).astype(np.int64)})
    return g, out
