"""Reading musicians.glb back for the tests: node transforms (glTF 2.0 section 3.7.3, T * R * S),
the animation's channels sampled at their keys, world-space vertices per figure. Written from
the glTF specification, not from takigi.scene.musicians, so the tests check what the file says."""

from __future__ import annotations

import numpy as np
import pygltflib

from takigi.scene.gltf import accessor_array


def _quat_matrix(q) -> np.ndarray:
    x, y, z, w = (float(v) for v in q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


class MusiciansGltf:
    def __init__(self, path):
        self.g = g = pygltflib.GLTF2().load(str(path))
        self.names = [n.name for n in g.nodes]
        self.index = {n: i for i, n in enumerate(self.names)}
        self.parent = {}
        for i, n in enumerate(g.nodes):
            for c in n.children or []:
                self.parent[c] = i
        anim = next(a for a in g.animations if a.name == "musicians")
        self.times = accessor_array(g, anim.samplers[0].input).reshape(-1).astype(np.float64)
        self.channels = {}
        for ch in anim.channels:
            smp = anim.samplers[ch.sampler]
            assert np.array_equal(accessor_array(g, smp.input).reshape(-1), self.times.astype(np.float32))
            self.channels[(ch.target.node, ch.target.path)] = accessor_array(g, smp.output).astype(np.float64)
        self._verts = {}

    def local(self, i: int, key: int | None) -> np.ndarray:
        n = self.g.nodes[i]
        t = np.array(n.translation or [0, 0, 0], float)
        r = np.array(n.rotation or [0, 0, 0, 1], float)
        if key is not None:
            if (i, "translation") in self.channels:
                t = self.channels[(i, "translation")][key]
            if (i, "rotation") in self.channels:
                r = self.channels[(i, "rotation")][key]
        m = np.eye(4)
        m[:3, :3] = _quat_matrix(r / np.linalg.norm(r))
        m[:3, 3] = t
        return m

    def world(self, i: int, key: int | None = None) -> np.ndarray:
        m = self.local(i, key)
        while i in self.parent:
            i = self.parent[i]
            m = self.local(i, key) @ m
        return m

    def mesh_vertices(self, i: int) -> np.ndarray:
        """POSITION of every primitive of node i's mesh (node frame)."""
        mesh = self.g.nodes[i].mesh
        if mesh not in self._verts:
            self._verts[mesh] = np.concatenate([accessor_array(self.g, p.attributes.POSITION).astype(np.float64)
                                                for p in self.g.meshes[mesh].primitives])
        return self._verts[mesh]

    def descendants(self, i: int) -> list[int]:
        out, stack = [], [i]
        while stack:
            k = stack.pop()
            out.append(k)
            stack += list(self.g.nodes[k].children or [])
        return out

    def figure_vertices(self, figure: str, key: int | None = None) -> np.ndarray:
        """World positions of all of a figure's vertices (bind pose with key None, else at key)."""
        pts = []
        for k in self.descendants(self.index[figure]):
            if self.g.nodes[k].mesh is None:
                continue
            v = self.mesh_vertices(k)
            m = self.world(k, key)
            pts.append(v @ m[:3, :3].T + m[:3, 3])
        return np.concatenate(pts)

    def node_world_position(self, name: str, key: int | None = None) -> np.ndarray:
        return self.world(self.index[name], key)[:3, 3]
