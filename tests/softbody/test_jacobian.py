"""The equilibrium's Jacobian d node positions / d grasp twists (:mod:`dom_tasks.softbody.jacobian`): the
linear-elastic answer of a stretched bar, the rigid motions (exact at any equilibrium: where the projected
Hessian is not), central differences of the solver's equilibria (with gravity and the table), and its
refusals."""

import numpy as np
import pytest
from transforms3d.quaternions import axangle2quat, qmult

from dom_tasks.softbody import NeoHookeanMaterial, SoftBodySim, SolverSettings, TablePlane, voxel_sponge
from dom_tasks.softbody.jacobian import EquilibriumJacobian, grasp_node_twists

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
TIGHT = SolverSettings(residual_tol=1e-11, linear_rtol_min=1e-11, predictor_rtol=1e-11, time_budget=None)


def bar_sim(poisson_ratio=0.3, gravity=(0.0, 0.0, 0.0), obstacles=(), size=(0.1, 0.02, 0.02)) -> SoftBodySim:
    """A bar along x held at its two end faces (grasp 0 at -x, grasp 1 at +x), frames at the world origin."""
    mesh = voxel_sponge(size, pitch=0.01)
    sim = SoftBodySim(mesh, NeoHookeanMaterial(poisson_ratio=poisson_ratio), gravity=gravity, obstacles=obstacles,
                      settings=TIGHT)
    for side in (-1, 1):
        sim.add_grasp(mesh.end_nodes(axis=0, side=side, width=1e-4), IDENTITY)
    return sim


def deformed(sim: SoftBodySim) -> np.ndarray:
    """Solve ``sim`` with grasp 1 pushed in, lifted and turned (compressed tets); return the poses."""
    poses = np.stack([IDENTITY, IDENTITY])[None].copy()
    poses[0, 1, :3] = [-0.02, 0.005, 0.01]
    poses[0, 1, 3:] = axangle2quat([0.2, 1.0, 0.3], 0.5)
    assert sim.solve(poses).all_converged
    return poses


def twisted(poses: np.ndarray, column: int, h: float) -> np.ndarray:
    """``poses`` (1, G, 7) moved by h along twist ``column``: grasp column // 6, its linear part (m) then its
    world-frame rotation about the frame's origin (rad)."""
    grasp, k = divmod(column, 6)
    out = poses.copy()
    if k < 3:
        out[0, grasp, k] += h
    else:
        out[0, grasp, 3:] = qmult(axangle2quat(np.eye(3)[k - 3], h), out[0, grasp, 3:])
    return out


def central_differences(sim: SoftBodySim, h: float = 1e-5) -> np.ndarray:
    """(N, 3, 6 G) central differences of env 0's equilibrium node positions along each grasp twist, each
    solve from ``sim``'s state (put back after)."""
    start, poses = sim.state.copy(), sim.grasp_poses
    columns = []
    for column in range(6 * sim.num_grasps):
        ends = []
        for sign in (1.0, -1.0):
            sim.state.assign(start)
            sim.solver.forget()
            assert sim.solve(twisted(poses, column, sign * h)).all_converged
            ends.append(sim.positions[0])
        columns.append((ends[0] - ends[1]) / (2 * h))
    sim.state.assign(start)
    sim.solver.forget()
    return np.stack(columns, axis=-1)


def relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def test_stretched_bar_is_the_linear_elastic_answer():
    """At rest, with Poisson ratio 0 and no gravity, moving one end face along the bar stretches it uniformly
    (uniaxial stress, no lateral contraction: an affine field that linear tets hold exactly): node x moves by
    (x - x0) / L along the bar per metre of the +x end's motion, (x1 - x) / L per metre of the -x end's."""
    sim = bar_sim(poisson_ratio=0.0)
    jacobian = EquilibriumJacobian(sim.model).node_jacobian(sim.state)[0]  # (N, 3, 12)
    x = sim.positions[0][:, 0]
    x0, x1 = x.min(), x.max()
    expected = np.zeros((len(x), 3, 2))
    expected[:, 0, 0], expected[:, 0, 1] = (x1 - x) / (x1 - x0), (x - x0) / (x1 - x0)
    np.testing.assert_allclose(jacobian[:, :, [0, 6]], expected, atol=1e-9)


@pytest.mark.parametrize("projected", [False, True])
def test_rigid_motions_are_exact_at_a_deformed_equilibrium(projected):
    """Without gravity the energy is invariant under rigid motions, so at any equilibrium moving both grasps
    as one rigid body moves every node with it: both grasps translated by v -> every node by v; turned by w
    about a point c (grasp g's twist (w x (p_g - c), w)) -> node x by w x (x - c). The exact Hessian gives this
    to round-off; the PSD-projected one, with compressed tets, does not."""
    sim = bar_sim()
    poses = deformed(sim)
    jacobian = EquilibriumJacobian(sim.model, projected=projected).node_jacobian(sim.state)[0]
    x = sim.positions[0]
    translation = jacobian[..., 0:3] + jacobian[..., 6:9]
    w, c = np.array([0.3, -0.5, 0.8]), np.array([0.01, 0.02, -0.03])
    twist = np.concatenate([np.concatenate([np.cross(w, poses[0, g, :3] - c), w]) for g in range(2)])
    rotation = jacobian @ twist
    errors = relative(translation, np.broadcast_to(np.eye(3), translation.shape)), \
        relative(rotation, np.cross(w, x - c))
    if projected:
        assert max(errors) > 1e-2  # the projection is no Jacobian where tets are compressed
    else:
        assert max(errors) < 1e-9


def test_matches_central_differences_with_gravity_and_the_table():
    """A bar lying on the table, one end pushed in and turned: every column (both grasps' six twist components)
    equals the central differences of the solver's equilibria, to 1e-6 relative (Frobenius)."""
    sim = bar_sim(gravity=(0.0, 0.0, -9.81), obstacles=(TablePlane(0.0),), size=(0.06, 0.02, 0.02))
    deformed(sim)
    assert sim.model.contacts.num_planes == 1
    z = sim.positions[0][:, 2]
    assert z.min() < 0.0  # some nodes in contact: the table's penalty is in the Hessian
    jacobian = EquilibriumJacobian(sim.model).node_jacobian(sim.state)[0]
    assert relative(jacobian, central_differences(sim)) < 1e-6


def test_grasped_rows_are_the_rigid_frames():
    """The grasped nodes' rows: [I, -[r]x] in their own grasp's columns, zero in the other's."""
    sim = bar_sim()
    poses = deformed(sim)
    twists = grasp_node_twists(sim.model, poses)
    ids = sim.model.grasps.node_ids
    r = sim.positions[0][ids[1]] - poses[0, 1, :3]
    w = np.array([0.1, 0.2, -0.3])
    np.testing.assert_allclose(twists[0, len(ids[0]):, :, 9:] @ w, np.cross(w, r), atol=1e-15)
    np.testing.assert_array_equal(twists[0, :len(ids[0]), :, 6:], 0.0)
    np.testing.assert_array_equal(twists[0, len(ids[0]):, :, 6:9], np.broadcast_to(np.eye(3), (len(ids[1]), 3, 3)))


def test_refusals():
    sim, other = bar_sim(), bar_sim()
    jacobian = EquilibriumJacobian(sim.model)
    with pytest.raises(ValueError, match="another model"):
        jacobian.node_jacobian(other.state)
    x = sim.positions
    x[0, 5] += 0.003
    sim.set_positions(x)
    with pytest.raises(ValueError, match=r"env\(s\) \[0\] not at an equilibrium"):
        jacobian.node_jacobian(sim.state)
    bare = SoftBodySim(voxel_sponge((0.04, 0.02, 0.02), pitch=0.01))
    with pytest.raises(ValueError, match="no grasps"):
        EquilibriumJacobian(bare.model).node_jacobian(bare.state)


def test_envs_are_independent_and_selectable():
    """Two envs deformed differently: each env's Jacobian is the one of a one-env sim in its state, and
    ``envs`` picks them in the order given."""
    mesh = voxel_sponge((0.1, 0.02, 0.02), pitch=0.01)
    sim = SoftBodySim(mesh, num_envs=2, gravity=(0.0, 0.0, 0.0), settings=TIGHT)
    for side in (-1, 1):
        sim.add_grasp(mesh.end_nodes(axis=0, side=side, width=1e-4), IDENTITY)
    single = bar_sim()
    poses = deformed(single)
    other = np.stack([IDENTITY, IDENTITY])[None].copy()
    other[0, 1, :3] = [0.005, 0.0, -0.005]
    assert sim.solve(np.concatenate([other, poses])).all_converged
    both = EquilibriumJacobian(sim.model).node_jacobian(sim.state, envs=[1, 0])
    np.testing.assert_allclose(both[0], EquilibriumJacobian(single.model).node_jacobian(single.state)[0],
                               rtol=0, atol=1e-9 * np.abs(both[0]).max())
    assert relative(both[1], both[0]) > 1e-2


def test_superlu_without_cholmod_gives_the_same_jacobian(monkeypatch):
    """Without scikit-sparse the free block is factorised by SuperLU: the same Jacobian to round-off."""
    sim = bar_sim()
    deformed(sim)
    with_cholmod = EquilibriumJacobian(sim.model).node_jacobian(sim.state)
    monkeypatch.setattr("dom_tasks.softbody.jacobian.cholmod_available", lambda: False)
    without = EquilibriumJacobian(sim.model).node_jacobian(sim.state)
    np.testing.assert_allclose(without, with_cholmod, rtol=0, atol=1e-10 * np.abs(with_cholmod).max())
