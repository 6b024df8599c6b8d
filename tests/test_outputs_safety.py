"""Outputs never delete what takigi did not write (issue 22, item 1; takigi.atomic.check_output).

Each case reproduces a finding: before the check, every one of these exited 0 and replaced
the user's folder (or the input) by takigi's output."""

import json

import numpy as np
import pytest

from takigi.atomic import (BTF_WEB, MATERIAL, OBSERVATION_STORE, check_output, commit_dir, output_kind,
                           partial_dir)
from takigi.capture.merge import merge_capture
from takigi.capture.store import open_store
from takigi.cli import main
from takigi.errors import InputError


def _victim(path):
    """A user's folder of their own files."""
    path.mkdir(parents=True)
    (path / "thesis.txt").write_text("four years of work")
    (path / "photos").mkdir()
    (path / "photos" / "a.jpg").write_bytes(b"\xff\xd8 not really a jpeg")
    return path


def _intact(path):
    return ((path / "thesis.txt").read_text() == "four years of work"
            and (path / "photos" / "a.jpg").read_bytes() == b"\xff\xd8 not really a jpeg")


@pytest.fixture
def capture(tmp_path):
    """A hand-made 2-direction, 2-exposure 8-bit capture (as tests/capture's hand_capture)."""
    from PIL import Image
    folder = tmp_path / "cap"
    rng = np.random.default_rng(0)
    images = []
    for d, (t, p) in enumerate([(0, 0), (30, 90)]):
        for k, ex in enumerate([0.01, 0.1]):
            name = f"images/d{d}_x{k}.png"
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            Image.fromarray(rng.integers(20, 200, (8, 10, 3)).astype(np.uint8)).save(folder / name)
            images.append({"file": name, "light": {"theta_deg": t, "phi_deg": p}, "exposure_s": ex,
                           "white": {"file": f"white/d{d}.png", "exposure_s": 0.01}})
        (folder / "white").mkdir(exist_ok=True)
        Image.fromarray(np.full((8, 10, 3), 180, np.uint8)).save(folder / f"white/d{d}.png")
    doc = {"format": "takigi.capture", "version": 1, "camera": {"bit_depth": 8, "response": "srgb"},
           "sample": {}, "images": images}
    (folder / "manifest.json").write_text(json.dumps(doc))
    return folder


def test_merge_refuses_a_users_folder(capture, tmp_path, capsys):
    victim = _victim(tmp_path / "victim")
    with pytest.raises(InputError, match="not a takigi output.*even with --force") as exc:
        merge_capture(capture, victim, quiet=True)
    assert str(victim) in str(exc.value)
    assert main(["capture", "merge", str(capture), str(victim), "--quiet", "--force"]) == 2
    assert "not a takigi output" in capsys.readouterr().err
    assert _intact(victim) and not partial_dir(victim).exists()


def test_merge_refuses_its_own_inputs(capture):
    manifest = capture / "manifest.json"
    before = manifest.read_text()
    with pytest.raises(InputError, match="the output is the input"):
        merge_capture(capture, manifest, quiet=True)
    with pytest.raises(InputError, match="holding the input"):       # the capture folder itself
        merge_capture(capture, capture, quiet=True)
    with pytest.raises(InputError, match="holding the input"):       # a folder holding its images
        merge_capture(capture, capture / "images", quiet=True)
    assert manifest.read_text() == before and (capture / "images" / "d0_x0.png").is_file()


def test_merge_replaces_its_own_store_and_an_empty_folder(capture, tmp_path):
    empty = tmp_path / "empty.zarr"
    empty.mkdir()
    merge_capture(capture, empty, quiet=True)
    assert output_kind(empty) == OBSERVATION_STORE
    merge_capture(capture, empty, quiet=True)                        # a rerun replaces the older store
    assert open_store(empty).shape[0] == 2


def test_another_kind_needs_force_and_a_file_is_never_replaced(capture, tmp_path):
    web = tmp_path / "web"
    web.mkdir()
    (web / "btf.json").write_text(json.dumps({"format": "takigi-btf-web", "version": 1}))
    (web / "L0_diffuse.bin").write_bytes(b"\0" * 8)
    assert output_kind(web) == BTF_WEB
    with pytest.raises(InputError, match="holds a takigi web BTF export, not a observation store.*--force"):
        merge_capture(capture, web, quiet=True)
    assert (web / "btf.json").is_file()
    merge_capture(capture, web, quiet=True, force=True)
    assert output_kind(web) == OBSERVATION_STORE
    f = tmp_path / "notes.zarr"
    f.write_text("a file of the user's")
    with pytest.raises(InputError, match="exists and is a file"):
        merge_capture(capture, f, quiet=True, force=True)
    assert f.read_text() == "a file of the user's"


def test_commit_dir_refuses_at_the_last_moment(tmp_path):
    """A user's folder created while the job ran is not replaced by the commit either."""
    out = tmp_path / "store.zarr"
    part = partial_dir(out)
    part.mkdir()
    (part / "zarr.json").write_text(json.dumps({"attributes": {"format": "takigi.observations"}}))
    _victim(out)
    with pytest.raises(InputError, match="not a takigi output"):
        commit_dir(out, OBSERVATION_STORE)
    assert _intact(out) and part.is_dir()


def test_simulate_refuses_a_users_folder(tmp_path, capsys):
    victim = _victim(tmp_path / "victim")
    assert main(["capture", "simulate", str(victim), "--size", "4", "--theta-step-deg", "30",
                 "--phi-step-deg", "120", "--quiet"]) == 2
    assert "not a takigi output" in capsys.readouterr().err
    assert _intact(victim) and not partial_dir(victim).exists()


def test_export_web_refuses_a_users_folder_and_its_input(tmp_path, capsys):
    victim = _victim(tmp_path / "victim")
    store = tmp_path / "kinran.btf.zarr"
    store.mkdir()
    (store / "zarr.json").write_text(json.dumps({"zarr_format": 3, "node_type": "group",
                                                 "attributes": {"format": "takigi-btf"}}))
    assert main(["btf", "export-web", str(store), "-o", str(victim)]) == 2
    assert "not a takigi output" in capsys.readouterr().err and _intact(victim)
    assert main(["btf", "export-web", str(store), "-o", str(store), "--force"]) == 2
    assert "the output is the input" in capsys.readouterr().err
    assert (store / "zarr.json").is_file()


def test_export_web_library_refuses_before_writing(tmp_path):
    from takigi.btf.web import export_web
    victim = _victim(tmp_path / "victim")
    with pytest.raises(InputError, match="not a takigi output"):
        export_web(None, victim)          # refused before the BTF is even looked at
    assert _intact(victim)


def test_fit_refuses_a_users_folder_and_its_store(tmp_path, capsys):
    from takigi.capture.observations import from_arrays
    from takigi.fit import fit
    from takigi.fit.synthetic import ogm_light_dirs
    victim = _victim(tmp_path / "victim")
    ld = ogm_light_dirs(theta_step=30.0, phi_step=60.0)
    cap = from_arrays(np.full((len(ld), 2, 2, 3), 0.3), ld)
    with pytest.raises(InputError, match="not a takigi output"):
        fit(cap, out=victim, quiet=True)
    assert _intact(victim)
    store = tmp_path / "cap.npz"
    np.savez(store, observations=cap.observations, light_dirs=ld)
    assert main(["fit", str(store), "-o", str(store), "-q"]) == 2
    assert "the output is the input" in capsys.readouterr().err
    assert main(["fit", str(store), "-o", str(victim), "-q"]) == 2
    assert _intact(victim)


def test_check_output_inside_an_input_directory(tmp_path):
    store = tmp_path / "s.zarr"
    store.mkdir()
    with pytest.raises(InputError, match="inside the input"):
        check_output(store / "material", MATERIAL, inputs=[store])
    check_output(tmp_path / "material", MATERIAL, inputs=[store])      # a sibling is fine


def test_commit_dir_leaves_a_users_dot_old_folder_alone(tmp_path):
    """commit_dir used to move the older output to a fixed `<out>.old` after deleting
    whatever had that name."""
    out = tmp_path / "store.zarr"
    for content in ("first", "second"):
        part = partial_dir(out)
        part.mkdir()
        (part / "zarr.json").write_text(json.dumps({"attributes": {"format": "takigi.observations"},
                                                    "content": content}))
        if content == "second":
            _victim(tmp_path / "store.zarr.old")
        commit_dir(out, OBSERVATION_STORE)
    assert json.loads((out / "zarr.json").read_text())["content"] == "second"
    assert _intact(tmp_path / "store.zarr.old")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["store.zarr", "store.zarr.old"]


def test_merge_keeps_a_users_folder_named_like_its_partial(capture, tmp_path):
    victim = _victim(tmp_path / "obs.zarr.partial")
    with pytest.raises(InputError, match="not an unfinished observation store"):
        merge_capture(capture, tmp_path / "obs.zarr", quiet=True, resume=False)
    with pytest.raises(InputError, match="not an unfinished observation store"):
        merge_capture(capture, tmp_path / "obs.zarr", quiet=True)
    assert _intact(victim) and not (tmp_path / "obs.zarr").exists()


def _linked_tree(tmp_path):
    """Folders and files reached through symlinks: a linked folder, a linked file, a link
    to a link, a dangling link."""
    real = tmp_path / "real"
    (real / "images").mkdir(parents=True)
    (real / "images" / "a.png").write_bytes(b"x")
    (tmp_path / "via").symlink_to(real)                                  # a linked folder
    (real / "images" / "b.png").symlink_to(real / "images" / "a.png")    # a linked file
    (tmp_path / "c.png").symlink_to(tmp_path / "via" / "images" / "b.png")   # a link to a link
    (tmp_path / "gone.png").symlink_to(tmp_path / "nowhere" / "x.png")   # dangling
    return real


def test_path_resolver_is_realpath(tmp_path, monkeypatch):
    """takigi.atomic.PathResolver (each folder resolved once) gives os.path.realpath's answer."""
    import os

    from takigi.atomic import PathResolver
    _linked_tree(tmp_path)
    monkeypatch.chdir(tmp_path)
    paths = ["via/images/a.png", "via/images/b.png", "c.png", "gone.png", "via/images/missing.png",
             "via/images/../images/a.png", "via/images/..", "via/", "via", ".", "a-missing-file",
             str(tmp_path / "via" / "images" / "a.png"), tmp_path / "c.png"]
    r = PathResolver()
    for p in paths + paths:          # the second round from the folder cache
        real, st = r.resolve_stat(p)
        assert real == os.path.realpath(p), p
        assert (st is None) == (not os.path.exists(p)), p
        if st is not None:
            assert (st.st_size, st.st_mtime_ns) == (os.stat(p).st_size, os.stat(p).st_mtime_ns), p


def test_check_output_sees_through_symlinks(tmp_path):
    """An output that is an input, holds one or lies inside one only through symlinks is
    refused as one named directly is."""
    real = _linked_tree(tmp_path)
    inputs = [tmp_path / "via" / "images" / "a.png", tmp_path / "c.png"]
    with pytest.raises(InputError, match="the output is the input"):
        check_output(real / "images" / "a.png", OBSERVATION_STORE, inputs=inputs)
    with pytest.raises(InputError, match="holding the input"):
        check_output(real / "images", OBSERVATION_STORE, inputs=inputs)
    with pytest.raises(InputError, match="holding the input"):       # c.png -> b.png -> a.png, in real/
        check_output(real, OBSERVATION_STORE, inputs=[tmp_path / "c.png"])
    with pytest.raises(InputError, match="inside the input"):
        check_output(tmp_path / "via" / "obs.zarr", OBSERVATION_STORE, inputs=[real])
    check_output(tmp_path / "obs.zarr", OBSERVATION_STORE, inputs=inputs)       # beside them is fine
    check_output(real / "images-other", OBSERVATION_STORE, inputs=inputs)       # a name sharing a prefix
