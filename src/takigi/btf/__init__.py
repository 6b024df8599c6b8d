"""Multi-resolution BTF with K specular lobes per texel (issue 4; paper section 3.2).

Public API:
- build_pyramid(material, lobes=None) -> BTF         all levels, hierarchical EM in slope space
- naive_pyramid(material) -> BTF                   the parameter-averaging mipmap baseline
- pyramid.level0_from_material(material, K)        level 0: every fitted lobe (Material.extra_lobes
                                                   too) in K slots, EM-merged only where > K
- pyramid.material_from_level0(btf) -> Material    back, extra lobes from slots 1..K-1
- evaluate_level(btf, level, light_dirs, view_dir) reflectance factors of one level
- write_btf(btf, path) / read_btf(path)            the zarr store (docs/formats/btf.md)
- export_web(btf, dir) / read_web(dir)             float16 RGBA textures + btf.json
- write_material_set / read_material_set           materials.json
- build_material_set({name: (material, threads_per_cm, tile_threads)}, dir)  all weaves + materials.json
- relative_errors(reference, methods, levels)      relative L2 error per level and method
- quality.truth_btf(material) -> BTF               the metric's reference: level 0 = all lobes, exact
Docs: docs/btf.md (method, results), docs/formats/btf.md (formats).
"""

from takigi.btf.pyramid import BTF, BTFLevel, build_pyramid, naive_pyramid, level_sizes  # noqa: F401
from takigi.btf.evaluate import evaluate_level  # noqa: F401
from takigi.btf.store import read_btf, write_btf, btf_info  # noqa: F401
from takigi.btf.web import export_web, read_web  # noqa: F401
from takigi.btf.materialset import (MaterialEntry, build_material_set, make_entry,  # noqa: F401
                                    read_material_set, write_material_set)
from takigi.btf.quality import relative_errors  # noqa: F401
