"""Stable Neo-Hookean kernels against references: finite differences of the energy (gradient) and of the
gradient (Hessian, exact and PSD-projected), the PSD projection, and linear elasticity at the rest state."""

import numpy as np
import pytest
import warp as wp

from dom_tasks.softbody import NeoHookeanMaterial
from dom_tasks.softbody import elastic_kernels as ek

REST = np.array([[0.0, 0.0, 0.0], [1.0, 0.2, 0.0], [0.1, 1.0, 0.0], [0.2, 0.1, 1.2]]) * 0.01
MATERIAL = NeoHookeanMaterial(youngs_modulus=50e3, poisson_ratio=0.3)


class OneTet:
    """Energy, gradient (12,) and Hessian (12, 12; projected or exact) of one tet, through the Warp kernels."""

    def __init__(self):
        dm = (REST[1:] - REST[0]).T
        self.volume = np.linalg.det(dm) / 6.0
        self.tets = wp.array(np.array([[0, 1, 2, 3]], np.int32), dtype=wp.vec4i)
        self.dm_inv = wp.array(np.linalg.inv(dm)[None], dtype=wp.mat33d)
        self.vol = wp.array([self.volume], dtype=wp.float64)
        self.params = [wp.float64(v) for v in MATERIAL.stable_neo_hookean]

    def energy(self, x):
        e = wp.zeros(1, dtype=wp.float64)
        j = wp.full(1, 1e30, dtype=wp.float64)
        wp.launch(ek.elastic_energy_kernel, 1, inputs=[wp.array(x, dtype=wp.vec3d), self.tets, self.dm_inv,
                                                       self.vol, *self.params, 1, 4,
                                                       wp.ones(1, dtype=wp.int32), e, j])
        return e.numpy()[0]

    def gradient_hessian(self, x, projected=1):
        g = wp.zeros(4, dtype=wp.vec3d)
        values = wp.zeros(16, dtype=wp.mat33d)
        index = wp.array(np.arange(16, dtype=np.int32)[None], dtype=wp.int32)
        wp.launch(ek.elastic_gradient_hessian_kernel, 1,
                  inputs=[wp.array(x, dtype=wp.vec3d), self.tets, self.dm_inv, self.vol, *self.params, 1, 4,
                          wp.zeros(4, dtype=wp.int32), index, 16, wp.ones(1, dtype=wp.int32),
                          wp.ones(1, dtype=wp.int32), projected,
                          wp.zeros(4, dtype=wp.vec3d), g, values, wp.zeros(4, dtype=wp.vec3d)])
        k = values.numpy().reshape(4, 4, 3, 3).transpose(0, 2, 1, 3).reshape(12, 12)
        return g.numpy().reshape(-1), k


def finite_differences(tet, x, h=1e-7):
    g_fd, k_fd = np.zeros(12), np.zeros((12, 12))
    for i in range(12):
        d = np.zeros(12)
        d[i] = h
        d = d.reshape(4, 3)
        g_fd[i] = (tet.energy(x + d) - tet.energy(x - d)) / (2 * h)
        k_fd[:, i] = (tet.gradient_hessian(x + d)[0] - tet.gradient_hessian(x - d)[0]) / (2 * h)
    return g_fd, k_fd


DEFORMATIONS = {
    "stretch-shear": np.array([[1.2, 0.1, 0.0], [0.05, 0.9, 0.1], [0.0, -0.1, 1.1]]),
    "compressed": np.diag([0.5, 0.6, 0.7]),
    "inverted": np.diag([1.0, 1.0, -0.3]),
}


@pytest.mark.parametrize("name", DEFORMATIONS)
def test_exact_hessian_matches_finite_differences(name):
    """``projected=0``: the same eigensystem with its negative eigenvalues kept is the Hessian itself, also
    where the projection changes it (compressed and inverted tets)."""
    tet = OneTet()
    x = REST @ DEFORMATIONS[name].T + 0.003
    _, k = tet.gradient_hessian(x, projected=0)
    _, k_fd = finite_differences(tet, x)
    scale = np.abs(k).max()
    np.testing.assert_allclose(k, k_fd, atol=1e-6 * scale)


@pytest.mark.parametrize("name", DEFORMATIONS)
def test_gradient_and_projected_hessian_match_finite_differences(name):
    tet = OneTet()
    x = REST @ DEFORMATIONS[name].T + 0.003
    g, k = tet.gradient_hessian(x)
    g_fd, k_fd = finite_differences(tet, x)
    np.testing.assert_allclose(g, g_fd, rtol=0, atol=1e-7 * np.abs(g).max())
    scale = np.abs(k).max()
    np.testing.assert_allclose(k, k.T, atol=1e-12 * scale)
    assert np.linalg.eigvalsh(k).min() > -1e-10 * scale  # PSD
    # the projection only removes negative curvature: K_proj - K_exact is PSD, and zero where K_exact is PSD
    gap = np.linalg.eigvalsh(k - k_fd)
    assert gap.min() > -1e-6 * scale
    if np.linalg.eigvalsh(k_fd).min() > -1e-6 * scale:
        np.testing.assert_allclose(k, k_fd, atol=1e-6 * scale)
    else:
        assert gap.max() > 1e-3 * scale


def test_rest_state_is_energy_and_stress_free_with_linear_elastic_stiffness():
    tet = OneTet()
    assert tet.energy(REST) == pytest.approx(0.0, abs=1e-15)
    assert tet.energy(REST + [0.1, -0.2, 0.3]) == pytest.approx(0.0, abs=1e-15)
    g, k = tet.gradient_hessian(REST)
    np.testing.assert_allclose(g, 0.0, atol=1e-12)
    # linear-elastic tet stiffness V B^T C B (Voigt notation), independent of the kernels
    mu, lam = MATERIAL.lame_linear
    c = np.zeros((6, 6))
    c[:3, :3] = lam
    c[:3, :3] += 2 * mu * np.eye(3)
    c[3:, 3:] = mu * np.eye(3)
    grads = np.vstack([-np.linalg.inv((REST[1:] - REST[0]).T).sum(axis=0),
                       np.linalg.inv((REST[1:] - REST[0]).T)])  # (4, 3) shape-function gradients
    b = np.zeros((6, 12))
    for a, (gx, gy, gz) in enumerate(grads):
        b[:, 3 * a:3 * a + 3] = [[gx, 0, 0], [0, gy, 0], [0, 0, gz], [gy, gx, 0], [0, gz, gy], [gz, 0, gx]]
    np.testing.assert_allclose(k, tet.volume * b.T @ c @ b, atol=1e-9 * np.abs(k).max())
