"""Blender (pip `bpy`, Blender as a Python module) imports the exported .glb and finds the
meshes, the costume's fallback material (its anisotropy wired), the fire lights and the
performance as an action.

bpy pins numpy 1.26 and is ~800 MB installed, so it cannot live in the project venv
(numpy 2): this test runs the import in a separate interpreter named by the environment
.venv-bpy, which `make test` makes (scripts/test-setup.sh, requirements-bpy.lock), or one
named by TAKIGI_BPY_PYTHON; without either it is skipped, saying so
(docs/formats/gltf-export.md, "Checked by").
"""

import json
import subprocess

import pygltflib as g
import pytest

from takigi.export.gltf import export_gltf
from tests.export.test_gltf import _add_animation, _refresh_files
from tests.browser.fixture_bundle import build_fixture_bundle
from tests.export.bpy_python import SKIP_REASON, bpy_python

BPY = bpy_python()
SCRIPT = r"""
import sys, json, bpy
bpy.ops.wm.read_factory_settings(use_empty=True)
result = bpy.ops.import_scene.gltf(filepath=sys.argv[1])
c = bpy.data.materials.get("takigi_costume")
p = next(n for n in c.node_tree.nodes if n.type == "BSDF_PRINCIPLED") if c else None
print("TAKIGI" + json.dumps({
    "result": sorted(result), "meshes": sorted(m.name.split(".")[0] for m in bpy.data.meshes),
    "materials": sorted(m.name for m in bpy.data.materials),
    "actions": [a.name for a in bpy.data.actions],
    "lights": sorted(l.type for l in bpy.data.lights),
    "armatures": len(bpy.data.armatures),
    "costume_users": sum(1 for o in bpy.data.objects if o.type == "MESH"
                         and any(s.material == c for s in o.material_slots)) if c else 0,
    "aniso_linked": bool(p and p.inputs["Anisotropic"].is_linked),
    "normal_linked": bool(p and p.inputs["Normal"].is_linked)}))
"""


@pytest.mark.skipif(not BPY, reason=SKIP_REASON)
def test_blender_imports_the_scene(tmp_path):
    root = build_fixture_bundle(tmp_path / "bundle", swatch=16)
    _add_animation(root / "geometry" / "performer.glb")
    _refresh_files(root)
    out = export_gltf(root, tmp_path / "scene.glb")
    gl = g.GLTF2().load_binary(str(out))
    run = subprocess.run([BPY, "-c", SCRIPT, str(out)], capture_output=True, text=True, check=True)
    line = next(x for x in run.stdout.splitlines() if x.startswith("TAKIGI"))
    info = json.loads(line[len("TAKIGI"):])
    assert info["result"] == ["FINISHED"]
    assert {m.name for m in gl.meshes} <= set(info["meshes"])     # Blender may split a mesh, never drop one
    used = {gl.materials[p.material].name for m in gl.meshes for p in m.primitives if p.material is not None}
    assert used <= set(info["materials"]), info          # every material a primitive uses
    assert info["costume_users"] >= 2 and info["aniso_linked"] and info["normal_linked"]
    fires = gl.extensions["KHR_lights_punctual"]["lights"]
    assert fires and info["lights"] == ["POINT"] * len(fires) and info["armatures"] == 1
    assert any(a.startswith("performance") for a in info["actions"]), info["actions"]
