"""The quasi-static solver against references: a gravity cantilever against a linear P1 FEM of the same
mesh (scikit-fem) and Euler-Bernoulli, uniaxial stretch against the homogeneous Neo-Hookean solution, the
patch test and rigid motions."""

import numpy as np
import pytest
from scipy.optimize import minimize_scalar

from dom_tasks.softbody import NeoHookeanMaterial, SoftBodySim, voxel_sponge

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
E, NU, RHO, G = 50e3, 0.3, 40.0, 9.81


def p1_linear_cantilever_drop(mesh, clamped, tip):
    """Mean vertical tip displacement of linear elasticity with P1 tets (scikit-fem), clamped nodes fixed,
    under the body force rho g."""
    from skfem import Basis, ElementTetP1, ElementVector, LinearForm, MeshTet, condense, solve
    from skfem.models.elasticity import lame_parameters, linear_elasticity

    basis = Basis(MeshTet(mesh.vertices.T.astype(np.float64), mesh.tets.T.astype(np.int64)),
                  ElementVector(ElementTetP1()))
    stiffness = linear_elasticity(*lame_parameters(E, NU)).assemble(basis)

    @LinearForm
    def weight(v, w):
        return -RHO * G * v[2]

    load = weight.assemble(basis)
    fixed_dofs = basis.nodal_dofs[:, clamped].ravel()
    u = solve(*condense(stiffness, load, D=fixed_dofs))
    return u[basis.nodal_dofs[2, tip]].mean()


def test_cantilever_matches_linear_p1_fem_and_euler_bernoulli():
    mesh = voxel_sponge((0.20, 0.05, 0.04), 0.01)
    sim = SoftBodySim(mesh, NeoHookeanMaterial(E, NU, RHO), gravity=(0, 0, -G))
    clamped = mesh.end_nodes(axis=0, side=-1, width=1e-4)
    tip = mesh.end_nodes(axis=0, side=+1, width=1e-4)
    sim.add_grasp(clamped, IDENTITY)
    status = sim.solve(IDENTITY[None, None])
    assert status.all_converged, status.message
    drop = (sim.positions[0, tip, 2] - mesh.vertices[tip, 2]).mean()
    reference = p1_linear_cantilever_drop(mesh, clamped, tip)
    assert drop == pytest.approx(reference, rel=0.05)
    width, height, length = 0.05, 0.04, 0.20
    euler_bernoulli = -RHO * G * width * height * length**4 / (8 * E * width * height**3 / 12)
    assert euler_bernoulli == pytest.approx(-0.0118, abs=5e-5)
    assert drop == pytest.approx(euler_bernoulli, rel=0.25)


def snh_energy_density(f, material):
    """Stable Neo-Hookean psi(F) written independently of the kernels (Smith et al. 2018)."""
    mu, lam, alpha = material.stable_neo_hookean
    ic, j = np.sum(f * f), np.linalg.det(f)
    return mu / 2 * (ic - 3) + lam / 2 * ((j - alpha) ** 2 - (1 - alpha) ** 2) - mu / 2 * np.log((ic + 1) / 4)


def homogeneous_uniaxial_stress(stretch, material):
    """Nominal axial stress P_xx of a bar stretched by ``stretch`` with stress-free lateral faces."""

    def reduced(s):
        lateral = minimize_scalar(lambda t: snh_energy_density(np.diag([s, t, t]), material),
                                  bounds=(0.5, 1.2), method="bounded", options={"xatol": 1e-12}).x
        return snh_energy_density(np.diag([s, lateral, lateral]), material)

    h = 1e-5
    return (reduced(stretch + h) - reduced(stretch - h)) / (2 * h)


def test_uniaxial_stretch_force_matches_homogeneous_neo_hookean():
    length, side = 0.20, 0.02
    mesh = voxel_sponge((length, side, side), 0.005)
    material = NeoHookeanMaterial(E, NU, RHO)
    sim = SoftBodySim(mesh, material, gravity=(0, 0, 0))
    left = sim.add_grasp(mesh.end_nodes(axis=0, side=-1, width=1e-4), IDENTITY)
    sim.add_grasp(mesh.end_nodes(axis=0, side=+1, width=1e-4), IDENTITY)
    target = np.stack([IDENTITY, IDENTITY])[None].copy()
    target[0, 1, 0] = 0.2 * length
    status = sim.solve(target)
    assert status.all_converged, status.message
    x = sim.positions[0]
    # stretch of the middle half, where the clamped ends no longer matter
    v = mesh.vertices.astype(np.float64)
    a, b = np.isclose(v[:, 0], -0.05, atol=1e-6), np.isclose(v[:, 0], 0.05, atol=1e-6)
    middle_stretch = (x[b, 0].mean() - x[a, 0].mean()) / 0.10
    assert middle_stretch == pytest.approx(1.2, abs=0.01)
    force = -sim.grasp_forces()[0, left, 0]  # the bar pulls the left grasp towards +x
    assert force == pytest.approx(homogeneous_uniaxial_stress(middle_stretch, material) * side * side, rel=0.02)


def test_patch_test_affine_boundary_gives_affine_interior():
    mesh = voxel_sponge((0.06, 0.04, 0.04), 0.01)
    sim = SoftBodySim(mesh, gravity=(0, 0, 0))
    boundary = mesh.surface_node_ids
    for node in boundary:
        sim.add_grasp([node], np.concatenate([mesh.vertices[node], [1.0, 0, 0, 0]]))
    f = np.array([[1.15, 0.05, 0.0], [0.0, 0.92, 0.04], [0.03, 0.0, 1.06]])
    shift = np.array([0.01, -0.02, 0.005])
    affine = mesh.vertices.astype(np.float64) @ f.T + shift
    poses = np.tile([0.0, 0, 0, 1, 0, 0, 0], (1, len(boundary), 1))
    poses[0, :, :3] = affine[boundary]
    status = sim.solve(poses)
    assert status.all_converged, status.message
    interior = np.setdiff1d(np.arange(mesh.num_nodes), boundary)
    assert len(interior) > 0
    np.testing.assert_allclose(sim.positions[0, interior], affine[interior], atol=1e-8)


def test_rigid_motion_of_the_grasps_moves_the_body_rigidly_without_energy():
    mesh = voxel_sponge((0.12, 0.06, 0.03), 0.01)
    sim = SoftBodySim(mesh, gravity=(0, 0, 0))
    sim.add_grasp(mesh.end_nodes(axis=0, side=-1, width=0.015), IDENTITY)
    sim.add_grasp(mesh.end_nodes(axis=0, side=+1, width=0.015), IDENTITY)
    angle = 2.0  # radians about an oblique axis, through several sub-steps
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    q = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])
    pose = np.concatenate([[0.05, -0.03, 0.2], q])
    status = sim.solve(np.stack([pose, pose])[None])
    assert status.all_converged, status.message
    assert status.substeps > 1
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rotation = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
    expected = mesh.vertices.astype(np.float64) @ rotation.T + pose[:3]
    np.testing.assert_allclose(sim.positions[0], expected, atol=1e-9)
    assert abs(sim.energy().elastic[0]) < 1e-12
