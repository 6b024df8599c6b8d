"""Captures: manifests, importers, image readers, HDR merge, observation stores.

Public API (docs/capture.md, docs/formats/capture.md):
- `from_arrays(observations, light_dirs, view_dir=(0, 0, 1), variance=None)`: data in memory;
- `open_store(path) -> Observations`: a zarr store written by the merge;
- `merge_capture(manifest_or_folder, out)`: HDR merge into a store (streaming, resumable);
- `load_manifest`, `import_ogm`, `import_lp`, `ogm_protocol`, `read_image`.
"""

from takigi.capture.observations import Observations, from_arrays, iter_tiles  # noqa: F401


def __getattr__(name):
    # heavier modules load on first use, so `import takigi.capture` stays light
    lazy = {"open_store": "takigi.capture.store", "merge_capture": "takigi.capture.merge",
            "load_manifest": "takigi.capture.manifest", "import_ogm": "takigi.capture.ogm",
            "import_lp": "takigi.capture.lp", "ogm_protocol": "takigi.capture.protocol",
            "read_image": "takigi.capture.images"}
    if name in lazy:
        import importlib
        return getattr(importlib.import_module(lazy[name]), name)
    raise AttributeError(name)
