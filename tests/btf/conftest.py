"""Procedural level-0 materials for the pyramid tests (gold strips tilted two ways)."""

import numpy as np
import pytest

from takigi.material import Material


def strips_material(H=32, W=32, tilt_deg=20.0, model="beckmann", seed=0, jitter=0.0):
    """Gold strips whose normals tilt +-tilt about the y axis in 2x2-texel blocks (a
    checkerboard of blocks), over a matte ground: every coarse texel from level 2 on sees
    two specular directions."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:H, 0:W]
    a = np.tan(np.deg2rad(tilt_deg))
    sgn = np.where((x // 2 + y // 2) % 2 == 0, 1.0, -1.0)
    n = np.stack([sgn * a + jitter * rng.normal(size=(H, W)), jitter * rng.normal(size=(H, W)),
                  np.ones((H, W))], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    rho_d = np.broadcast_to([0.10, 0.075, 0.03], (H, W, 3)) * (1 + 0.2 * rng.uniform(size=(H, W, 1)))
    rho_s = np.broadcast_to([0.95, 0.72, 0.30], (H, W, 3)) * (0.5 if model == "paper" else 1.0)
    return Material(rho_d=np.array(rho_d, np.float32), rho_s=np.array(rho_s, np.float32), normal=n.astype(np.float32),
                    psi=np.full((H, W), 0.3, np.float32), sigma_x=np.full((H, W), 0.07, np.float32),
                    sigma_y=np.full((H, W), 0.11, np.float32), model=model)


def random_material(H=16, W=16, model="beckmann", seed=1):
    rng = np.random.default_rng(seed)
    n = rng.normal(size=(H, W, 3)) * [0.25, 0.25, 1.0]
    n[..., 2] = np.abs(n[..., 2]) + 0.6
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return Material(rho_d=rng.uniform(0, 0.5, (H, W, 3)).astype(np.float32),
                    rho_s=rng.uniform(0.05, 1, (H, W, 3)).astype(np.float32), normal=n.astype(np.float32),
                    psi=rng.uniform(0, np.pi, (H, W)).astype(np.float32),
                    sigma_x=rng.uniform(0.05, 0.3, (H, W)).astype(np.float32),
                    sigma_y=rng.uniform(0.05, 0.3, (H, W)).astype(np.float32), model=model)


@pytest.fixture
def strips():
    return strips_material


@pytest.fixture
def random_mat():
    return random_material


def multi_lobe_material(H=8, W=8, model="beckmann", seed=2, slots=1, fill=0.6, empty_primary=0.0):
    """A random material with `slots` extra lobe slots (takigi.material.ExtraLobes), each
    filled in a random `fill` share of the texels (tilted normals, own psi and sigma), the
    rest empty with the contract's nominal geometry; `empty_primary` share of texels get
    a primary rho_s of 0."""
    from takigi.material import ExtraLobes
    rng = np.random.default_rng(seed)
    mat = random_material(H, W, model=model, seed=seed)
    mat.rho_s[rng.uniform(size=(H, W)) < empty_primary] = 0.0
    e = ExtraLobes.empty(slots, (H, W))
    for j in range(slots):
        on = rng.uniform(size=(H, W)) < fill
        n = rng.normal(size=(H, W, 3)) * [0.3, 0.3, 1.0]
        n[..., 2] = np.abs(n[..., 2]) + 0.6
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        e.rho_s[j][on] = rng.uniform(0.05, 0.8, (int(on.sum()), 3))
        e.normal[j][on] = n[on]
        e.psi[j][on] = rng.uniform(0, np.pi, int(on.sum()))
        e.sigma_x[j][on] = rng.uniform(0.05, 0.3, int(on.sum()))
        e.sigma_y[j][on] = rng.uniform(0.05, 0.3, int(on.sum()))
    mat.extra_lobes = e
    return mat


@pytest.fixture
def multi_mat():
    return multi_lobe_material
