"""The pyramid's default K keeps every lobe of the material at level 0 (issue 23, item 5).

Level 0 is evaluated here apart from takigi.btf's own evaluator: each stored slot's lobe with
the model's numpy `reflectance` from its stored slope, sigma, psi and rho_s, the diffuse
term as docs/formats/btf.md states it (t rho_d max(l.n_hat, 0) where v.n_hat > 0), against
the material's own reference (takigi.fit.extra_lobes.reference_reflectance)."""

import numpy as np
import pytest

from takigi.btf import build_pyramid
from takigi.btf.pyramid import default_lobes
from takigi.btf.quality import dense_directions
from takigi.fit.extra_lobes import reference_reflectance
from takigi.models import get_model

L, V = dense_directions(12, ((0, 0), (40, 120)))


def _level0_reflectance(btf, mat, lights, view):
    """R (n, H, W, 3) of level 0 from its stored parameters (module docstring)."""
    lv = btf.levels[0]
    m = get_model(mat.model)
    opts = dict(mat.metadata.get("options", {}))
    l = np.asarray(lights, np.float64)[:, None, None, :]
    v = np.asarray(view, np.float64)
    nh = lv.diffuse_normal.astype(np.float64)
    nh /= np.linalg.norm(nh, axis=-1, keepdims=True)
    ci = np.sum(l * nh[None], axis=-1)
    co = np.sum(v * nh, axis=-1)[None]
    R = lv.diffuse_length.astype(np.float64)[None, ..., None] * lv.rho_d.astype(np.float64)[None] * \
        np.where((ci > 0) & (co > 0), ci, 0.0)[..., None]
    for k in range(lv.weight.shape[2]):
        s = lv.slope_mean[..., k, :].astype(np.float64)
        n = np.concatenate([s, np.ones(s.shape[:-1] + (1,))], -1)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            r = m.reflectance(l, v, n[None], lv.psi[..., k].astype(np.float64)[None],
                              lv.sigma[..., k, 0].astype(np.float64)[None], lv.sigma[..., k, 1].astype(np.float64)[None],
                              np.zeros(3), lv.rho_s[..., k, :].astype(np.float64)[None], **opts)
        R = R + np.where((lv.weight[..., k] > 0)[None, ..., None], np.nan_to_num(r), 0.0)
    return R


@pytest.mark.parametrize("slots", [1, 2, 3])
def test_default_k_keeps_every_lobe_at_level0(multi_mat, slots):
    mat = multi_mat(8, 8, slots=slots, fill=0.7)
    most = int(mat.lobe_count().max())
    assert most == slots + 1
    assert default_lobes(mat) == max(2, most)
    btf = build_pyramid(mat, levels=2)
    assert btf.lobes == max(2, most) and btf.source.get("level0_merged_texels", 0) == 0
    for view in ((0.0, 0.0, 1.0), tuple(V[-1])):
        got = _level0_reflectance(btf, mat, L, view)
        want = reference_reflectance(mat, L, view)
        err = np.sqrt(np.sum((got - want) ** 2) / np.sum(want ** 2))
        assert err < 1e-3, err
    if most > 2:
        # the old default K = 2 merges lobes at level 0: measurably off the material
        old = build_pyramid(mat, lobes=2, levels=1)
        got = _level0_reflectance(old, mat, L, (0.0, 0.0, 1.0))
        want = reference_reflectance(mat, L, (0.0, 0.0, 1.0))
        assert np.sqrt(np.sum((got - want) ** 2) / np.sum(want ** 2)) > 1e-2


def test_default_k_of_a_single_lobe_material_is_two(random_mat):
    mat = random_mat(4, 4)
    assert default_lobes(mat) == 2 and build_pyramid(mat, levels=1).lobes == 2
