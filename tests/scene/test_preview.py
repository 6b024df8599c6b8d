"""The CPU preview renderer (takigi.plots.scene): depth order, colours, camera."""

import numpy as np

from takigi.scene.gltf import GltfBuilder
from takigi.scene.mesh import quad


def _two_quads(path):
    gb = GltfBuilder()
    red = gb.material("red", base_color=(1, 0, 0, 1), double_sided=True)
    blue = gb.material("blue", base_color=(0, 0, 1, 1), double_sided=True)
    near = quad([-0.5, -0.5, 0.5], [0.5, -0.5, 0.5], [0.5, 0.5, 0.5], [-0.5, 0.5, 0.5])      # z = +0.5
    far = quad([-2, -2, -1], [2, -2, -1], [2, 2, -1], [-2, 2, -1])                          # z = -1, larger
    kids = [gb.node("near", mesh=gb.mesh("near", [(near, red)])), gb.node("far", mesh=gb.mesh("far", [(far, blue)]))]
    gb.node("root", children=kids, root=True)
    gb.write(path)


def test_nearer_surface_wins_and_camera_frames_it(tmp_path):
    from takigi.plots.scene import render

    p = tmp_path / "q.glb"
    _two_quads(p)
    img = render([p], eye=(0, 0, 5), target=(0, 0, 0), width=80, height=60, fov_deg=40, light=(0, 0, 1),
                 background=(0, 1, 0)).astype(int)
    c = img[30, 40]
    assert c[0] > 200 and c[2] < 30          # red quad in front of the blue one
    edge = img[30, 20]                       # outside the red quad, inside the blue one
    assert edge[2] > 200 and edge[0] < 30
    assert img[0, 0][1] > 200 and img[0, 0][0] < 30   # background at the corner
    # seen from behind, the blue quad hides the red one
    back = render([p], eye=(0, 0, -5), target=(0, 0, 0), width=80, height=60, fov_deg=40, light=(0, 0, 1))
    assert back[30, 40][2] > 200 and back[30, 40][0] < 30
