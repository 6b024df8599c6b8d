"""The default material set's chain (simulate_capture -> merge -> fit -> pyramid -> web), on a
reduced configuration so it runs in seconds; the full one runs in test_bundle."""

import json
import os

import pytest

import takigi.scene.materials as M

pytestmark = pytest.mark.slow


def test_chain_cache_and_resume(tmp_path, monkeypatch):
    monkeypatch.setenv("TAKIGI_CACHE", str(tmp_path))
    monkeypatch.setattr(M, "WEAVES", {"cotton": {"size": 16, "thread_texels": 8.0}})
    monkeypatch.setattr(M, "PROTOCOL", {"theta_step_deg": 9.0, "phi_step_deg": 15.0, "theta_max_deg": 87.0})
    real_hash = M.chain_source_hash()
    monkeypatch.setattr(M, "chain_source_hash", lambda: real_hash)   # others may edit the tree meanwhile
    path = M.default_material_set()
    doc = json.loads(path.read_text())
    (entry,) = doc["materials"]
    assert entry["name"] == "cotton" and entry["threads_per_cm"] == pytest.approx([25.0, 25.0])
    assert entry["tile_size_m"] == pytest.approx([16 * 50e-6, 16 * 50e-6])
    chain = json.loads((path.parent / "provenance.json").read_text())["chain"]["cotton"]
    assert "merge_capture" in chain["path"] and chain["lights"] > 100
    assert sorted(os.listdir(path.parent)) == ["cotton", "materials.json", "provenance.json"]   # no work dirs
    from takigi.btf.web import read_web

    assert read_web(path.parent / "cotton").lobes == 2
    # a second call is the cache; an interrupted build resumes from the exported weave
    assert M.default_material_set() == path
    part = path.parent.with_name(path.parent.name + ".partial")
    path.parent.rename(part)
    (part / "materials.json").unlink()
    again = M.default_material_set()
    assert json.loads((again.parent / "cotton" / "chain.json").read_text())["simulate_s"] == chain["simulate_s"]
    # the key follows the chain's source code
    key1 = M._key(0)[0]
    monkeypatch.setattr(M, "chain_source_hash", lambda: "0" * 16)
    assert M._key(0)[0] != key1
    assert len(real_hash) == 16 and all(c in "0123456789abcdef" for c in real_hash)


def test_chain_sources_leave_out_what_the_chain_never_runs():
    names = {str(p.relative_to(p.parents[1])) for p in M.chain_source_files()}
    for on_chain in ("fit/kernel.py", "capture/merge.py", "sim/capture.py", "btf/pyramid.py", "models/beckmann.py"):
        assert on_chain in names
    for off_chain in ("fit/cli.py", "fit/distributed.py", "capture/distributed.py", "capture/cli_import.py",
                      "sim/mitsuba_render.py", "sim/weave_geometry.py"):
        assert off_chain not in names
    # and none of those is imported by a module that is on the chain, outside a --cluster branch
    import re

    for path in M.chain_source_files():
        for line in path.read_text().splitlines():
            m = re.match(r"\s*(?:from|import) takigi\.(\w+)\.(\w+)", line)
            if m and f"{m[1]}/{m[2]}.py" in {"sim/mitsuba_render.py", "sim/weave_geometry.py", "fit/cli.py"}:
                raise AssertionError(f"{path.name} imports {m[0].strip()}")
