"""Every writer's output against the rule (issue 22, item 1; takigi.atomic.check_output and
check_output_file): an existing output that is not a takigi output of the same kind is
refused, an output equal to or inside an input is refused, takigi's own earlier output is
replaced. One test per writer: scene build -o, btf material-set, render sequences, cloth
bake -o, export gltf/usd -o, motion import/export -o. Each refusal happens before any work."""

import json
import struct

import numpy as np
import pytest

from takigi.atomic import (CLOTH_BAKE_FILE, GLB_EXPORT, MATERIAL_SET_FILE, check_output_file)
from takigi.cli import main
from takigi.errors import InputError


def _victim(path):
    path.mkdir(parents=True)
    (path / "thesis.txt").write_text("four years of work")
    return path


def _intact(path):
    return (path / "thesis.txt").read_text() == "four years of work"


def _user_file(path, data=b"my own file"):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


def test_scene_build_refuses_a_users_folder_and_an_input(tmp_path, capsys):
    from takigi.scene.bundle import BundleOptions, build_bundle
    victim = _victim(tmp_path / "victim")
    with pytest.raises(InputError, match="not a takigi output"):
        build_bundle(victim, BundleOptions())
    assert main(["scene", "build", "-o", str(victim), "-q"]) == 2
    assert _intact(victim) and not (tmp_path / "victim.partial").exists()
    mats = tmp_path / "mats"
    _user_file(mats / "materials.json", b"{}")
    with pytest.raises(InputError, match="inside the input"):
        build_bundle(mats / "bundle", BundleOptions(btf=str(mats)))
    # another takigi output (an observation store's tag) needs force; force never a user's folder
    other = tmp_path / "store"
    other.mkdir()
    (other / "zarr.json").write_text(json.dumps({"attributes": {"format": "takigi.observations"}}))
    with pytest.raises(InputError, match="pass --force"):
        build_bundle(other, BundleOptions())
    with pytest.raises(InputError, match="even with --force"):
        build_bundle(victim, BundleOptions(), force=True)
    assert "Traceback" not in capsys.readouterr().err


def _stop_at_the_stage(monkeypatch):
    """build_bundle stops with InputError('stopped at the stage') where it would generate
    the stage, its first part: after every check of the output and the start of
    `OUT.partial`, before any long work."""
    import takigi.scene.stage as S

    def stop(*a, **k):
        raise InputError("stopped at the stage")
    monkeypatch.setattr(S, "build_stage", stop)


def test_scene_build_force_on_the_command_line(tmp_path, monkeypatch, capsys):
    """`takigi scene build --force` replaces another kind of takigi output, never a user's
    folder; without it the other kind is refused (build_bundle's `force`, now on the CLI)."""
    _stop_at_the_stage(monkeypatch)
    other = tmp_path / "store"
    other.mkdir()
    (other / "zarr.json").write_text(json.dumps({"attributes": {"format": "takigi.observations"}}))
    assert main(["scene", "build", "-o", str(other), "-q", "--no-cloth"]) == 2
    assert "pass --force" in capsys.readouterr().err
    assert main(["scene", "build", "-o", str(other), "-q", "--no-cloth", "--force"]) == 2
    err = capsys.readouterr().err
    assert "stopped at the stage" in err and "pass --force" not in err     # the output check let it through
    victim = _victim(tmp_path / "victim")
    assert main(["scene", "build", "-o", str(victim), "-q", "--force"]) == 2
    assert "even with --force" in capsys.readouterr().err and _intact(victim)
    assert (other / "zarr.json").is_file()          # nothing replaced before the build completes


def test_scene_build_deletes_only_its_own_partial(tmp_path, monkeypatch, capsys):
    """`OUT.partial` is deleted by a new build only where takigi wrote it (its marker file,
    written first by every build); a user's folder, file or link by that name is refused
    before anything is written, and named."""
    from takigi.scene.bundle import PARTIAL_MARKER, BundleOptions, build_bundle
    out = tmp_path / "bundle"
    victim = _victim(tmp_path / "bundle.partial")
    with pytest.raises(InputError, match="not an unfinished bundle takigi wrote") as e:
        build_bundle(out, BundleOptions())
    assert "bundle.partial" in str(e.value)
    assert main(["scene", "build", "-o", str(out), "-q"]) == 2
    assert "Traceback" not in capsys.readouterr().err
    assert _intact(victim) and sorted(p.name for p in victim.iterdir()) == ["thesis.txt"] and not out.exists()
    victim.rename(tmp_path / "kept")
    # a file and a symlink to a user's folder by that name: refused, the target untouched
    (tmp_path / "bundle.partial").write_text("my notes")
    with pytest.raises(InputError, match="a file or a link"):
        build_bundle(out, BundleOptions())
    (tmp_path / "bundle.partial").unlink()
    (tmp_path / "bundle.partial").symlink_to(tmp_path / "kept")
    with pytest.raises(InputError, match="a file or a link"):
        build_bundle(out, BundleOptions())
    assert _intact(tmp_path / "kept") and sorted(p.name for p in (tmp_path / "kept").iterdir()) == ["thesis.txt"]
    (tmp_path / "bundle.partial").unlink()
    # takigi's own interrupted build: marked from its first moment, so the next build deletes it
    _stop_at_the_stage(monkeypatch)
    with pytest.raises(InputError, match="stopped at the stage"):
        build_bundle(out, BundleOptions(cloth=False))
    part = tmp_path / "bundle.partial"
    assert (part / PARTIAL_MARKER).is_file() and (part / "geometry").is_dir()
    (part / "textures" / "left_over.png").write_bytes(b"from the interrupted build")
    with pytest.raises(InputError, match="stopped at the stage"):
        build_bundle(out, BundleOptions(cloth=False))     # it got past the partial: deleted and started anew
    assert not (part / "textures" / "left_over.png").exists() and (part / PARTIAL_MARKER).is_file()
    # a damaged marker is no longer takigi's mark: refused
    (part / PARTIAL_MARKER).write_text("{not json")
    with pytest.raises(InputError, match="no .takigi-partial.json marker"):
        build_bundle(out, BundleOptions(cloth=False))
    # an empty folder holds nothing to lose
    import shutil
    shutil.rmtree(part)
    part.mkdir()
    with pytest.raises(InputError, match="stopped at the stage"):
        build_bundle(out, BundleOptions(cloth=False))


def test_material_set_refuses_a_users_file_and_replaces_its_own(tmp_path, capsys):
    (tmp_path / "kinran").mkdir()
    (tmp_path / "kinran" / "btf.json").write_text("{}")
    out = _user_file(tmp_path / "materials.json", b'{"my": "notes"}')
    args = ["btf", "material-set", "-o", str(out), "--add", "kinran", "kinran", "40", "8"]
    assert main(args) == 2
    assert out.read_bytes() == b'{"my": "notes"}' and "not a material set takigi wrote" in capsys.readouterr().err
    out.unlink()
    assert main(args) == 0
    assert main(args[:-2] + ["60", "8"]) == 0                      # its own: replaced
    assert json.loads(out.read_text())["materials"][0]["threads_per_cm"] == [60.0, 60.0]
    assert MATERIAL_SET_FILE.ours(out)
    assert main(["btf", "material-set", "-o", str(tmp_path / "kinran"), "--add", "kinran", "kinran", "40", "8"]) == 2


def test_render_sequence_refuses_a_users_folder_and_the_bundle(tmp_path, monkeypatch):
    import takigi.view.render as R
    b = tmp_path / "b"
    b.mkdir()
    (b / "bundle.json").write_text("{}")
    monkeypatch.setattr(R, "render_frames", lambda bundle, times, paths, **kw: [p.write_bytes(b"png") for p in paths])
    victim = _victim(tmp_path / "victim")
    with pytest.raises(InputError, match="not a takigi output"):
        R.render_sequence(b, victim, start=0.0, frames=2, fps=4.0)
    assert _intact(victim) and not (tmp_path / "victim.partial").exists()
    with pytest.raises(InputError, match="inside the input"):
        R.render_sequence(b, b / "frames", start=0.0, frames=2, fps=4.0)
    out = tmp_path / "seq"
    R.render_sequence(b, out, start=0.0, frames=2, fps=4.0)
    R.render_sequence(b, out, start=0.0, frames=3, fps=4.0)          # its own: replaced
    assert sorted(p.name for p in out.glob("*.png")) == ["frame_00000.png", "frame_00001.png", "frame_00002.png"]


def _fake_bundle(path):
    path.mkdir()
    (path / "bundle.json").write_text(json.dumps({"performer": {"source": "generated"}}))
    return path


def test_cloth_bake_refuses_a_users_file_and_the_bundle(tmp_path, capsys):
    bundle = _fake_bundle(tmp_path / "bundle")
    mine = _user_file(tmp_path / "cloth.npz", b"PK not a bake")
    assert main(["cloth", "bake", str(bundle), "-o", str(mine), "--scripted"]) == 2
    assert mine.read_bytes() == b"PK not a bake"
    assert "not a cloth bake takigi wrote" in capsys.readouterr().err
    assert main(["cloth", "bake", str(bundle), "-o", str(bundle / "c.npz"), "--scripted"]) == 2
    assert "inside the input" in capsys.readouterr().err
    from takigi.cloth.bake import write_bake
    write_bake(tmp_path / "ours.npz", {k: np.zeros((1, 1), np.float32) for k in __import__(
        "takigi.cloth.bake", fromlist=["ARRAYS"]).ARRAYS}, {})
    assert CLOTH_BAKE_FILE.ours(tmp_path / "ours.npz") and not CLOTH_BAKE_FILE.ours(mine)


def _glb(path, generator):
    js = json.dumps({"asset": {"version": "2.0", "generator": generator}}).encode()
    js += b" " * (-len(js) % 4)
    path.write_bytes(b"glTF" + struct.pack("<II", 2, 12 + 8 + len(js)) + struct.pack("<I4s", len(js), b"JSON") + js)
    return path


def test_export_gltf_and_usd_refuse_a_users_file(tmp_path, capsys):
    bundle = _fake_bundle(tmp_path / "bundle")
    theirs = _glb(tmp_path / "model.glb", "Blender I/O")
    assert main(["export", "gltf", str(bundle), "-o", str(theirs)]) == 2
    assert "not a glTF export takigi wrote" in capsys.readouterr().err
    assert GLB_EXPORT.ours(_glb(tmp_path / "ours.glb", "takigi.export.gltf")) and not GLB_EXPORT.ours(theirs)
    check_output_file(tmp_path / "ours.glb", GLB_EXPORT, inputs=[bundle])          # its own: may be replaced
    usd = _user_file(tmp_path / "scene.usda", b"#usda 1.0\n(\n    doc = \"my own stage\"\n)\n")
    assert main(["export", "usd", str(bundle), "-o", str(usd)]) == 2
    assert "not a USD export takigi wrote" in capsys.readouterr().err
    assert usd.read_bytes().startswith(b"#usda 1.0") and _intact(_victim(tmp_path / "v"))
    assert main(["export", "gltf", str(bundle), "-o", str(bundle / "x.glb")]) == 2
    assert "inside the input" in capsys.readouterr().err


def test_motion_export_refuses_a_users_file(tmp_path, capsys):
    bvh = _user_file(tmp_path / "take.bvh", b"HIERARCHY\nmy own take\n")
    assert main(["motion", "export", str(bvh), "-o", str(bvh)]) == 2
    assert "the output is the input" in capsys.readouterr().err
    other = _user_file(tmp_path / "other.htr", b"my own htr\n")
    assert main(["motion", "export", str(bvh), "-o", str(other)]) == 2
    assert other.read_bytes() == b"my own htr\n"
    clip = _user_file(tmp_path / "x.clip.npz", b"not a clip")
    assert main(["motion", "import", str(bvh), "-o", str(clip)]) == 2
    assert clip.read_bytes() == b"not a clip"
    assert "Traceback" not in capsys.readouterr().err


def test_render_frame_refuses_a_users_png_and_replaces_its_own(tmp_path, monkeypatch):
    from PIL import Image

    import takigi.view.render as R
    from takigi.atomic import RENDER_FRAME
    from takigi.pngtext import mark_png, png_software
    b = tmp_path / "b"
    b.mkdir()
    (b / "bundle.json").write_text("{}")
    mine = tmp_path / "holiday.png"
    Image.fromarray(np.zeros((4, 4, 3), np.uint8)).save(mine)
    before = mine.read_bytes()
    calls = []
    monkeypatch.setattr(R, "render_frames", lambda bundle, times, paths, **kw: calls.append(paths) or paths)
    with pytest.raises(InputError, match="not a rendered frame takigi wrote"):
        R.render_frame(b, 1.0, mine)
    assert mine.read_bytes() == before and not calls
    with pytest.raises(InputError, match="inside the input"):
        R.render_frame(b, 1.0, b / "f.png")
    # the mark render_frames puts on every frame: a tEXt chunk the PNG still decodes with
    ours = tmp_path / "frame.png"
    Image.fromarray(np.full((4, 4, 3), 7, np.uint8)).save(ours)
    mark_png(ours, "takigi render")
    assert png_software(ours) == "takigi render" and RENDER_FRAME.ours(ours) and not RENDER_FRAME.ours(mine)
    assert np.array_equal(np.asarray(Image.open(ours)), np.full((4, 4, 3), 7, np.uint8))
    R.render_frame(b, 1.0, ours)
    assert calls == [[ours]]


def test_export_maps_and_rti_refuse_an_output_inside_their_input(tmp_path, capsys):
    mat = _victim(tmp_path / "mat")
    assert main(["export", "maps", str(mat), "-o", str(mat / "maps")]) == 2
    assert "inside the input" in capsys.readouterr().err
    assert main(["export", "rti", str(mat), "-o", str(mat)]) == 2
    assert "the output is the input" in capsys.readouterr().err
    assert _intact(mat) and sorted(p.name for p in mat.iterdir()) == ["thesis.txt"]
