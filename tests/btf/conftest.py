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
