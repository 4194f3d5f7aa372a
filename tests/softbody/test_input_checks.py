"""Nothing silent at the inputs (issue 16): meshes, cuts, obstacles and gravity that are not finite or not in
range are refused with a ValueError naming the value and the allowed range; a grasp turn of more than
180 degrees in one solve is refused when quaternion signs count."""

import numpy as np
import pytest

from dom_tasks.softbody import (
    RemoveBox,
    Slit,
    SoftBodySim,
    SolverSettings,
    StaticBox,
    TablePlane,
    TetMesh,
    sponge_l,
    sponge_slit,
    sponge_square_hole,
    square_hole,
    voxel_sponge,
)
from dom_tasks.softbody.poses import align_quaternions, rotation_angle, signed_rotation_angle

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
MESH = voxel_sponge((0.10, 0.04, 0.03), 0.01)
TET = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("pitch", [np.nan, np.inf, -np.inf, 0.0, -0.01, 0.05, 1.0])
def test_voxel_sponge_refuses_a_pitch_that_is_not_finite_or_not_within_the_smallest_size(pitch):
    # before: nan / inf / 0.05 > 0.04 m gave a one-voxel (8-node) mesh without a word
    with pytest.raises(ValueError, match=r"pitch must be finite and in \(0, 0.04\] m .* got"):
        voxel_sponge((0.2, 0.12, 0.04), pitch)


@pytest.mark.parametrize("size", [(np.nan, 0.1, 0.04), (0.2, np.inf, 0.04), (0.2, 0.1, 0.0), (0.2, -0.1, 0.04),
                                  (0.2, 0.1)])
def test_voxel_sponge_refuses_sizes_that_are_not_three_finite_positive_lengths(size):
    # before: a NaN size built a NaN mesh that failed later, in an SVD
    with pytest.raises(ValueError, match="size must be 3 finite lengths > 0"):
        voxel_sponge(size, 0.01)


def test_the_largest_allowed_pitch_gives_one_voxel_across_the_thinnest_side():
    mesh = voxel_sponge((0.2, 0.12, 0.04), 0.04)
    assert np.ptp(mesh.vertices[:, 2]) == pytest.approx(0.04) and len(np.unique(mesh.vertices[:, 2])) == 2


def test_presets_and_cuts_refuse_values_that_are_not_finite_or_not_positive():
    with pytest.raises(ValueError, match="Slit.length must be a finite length > 0"):
        sponge_slit(slit_length=np.nan)
    with pytest.raises(ValueError, match="Slit.depth must be a finite length > 0"):
        Slit(depth=np.inf)
    with pytest.raises(ValueError, match="Slit.x must be a finite"):
        Slit(x=np.nan)
    with pytest.raises(ValueError, match="Slit.from_side"):
        Slit(from_side=0)
    with pytest.raises(ValueError, match="side must be a finite length > 0"):
        sponge_square_hole(hole_side=np.nan)
    with pytest.raises(ValueError, match="center_xy"):
        square_hole((np.nan, 0.0))
    with pytest.raises(ValueError, match="not NaN"):
        RemoveBox((np.nan, 0.0, 0.0), (1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="lo < hi"):
        RemoveBox((0.0, 0.0, 0.0), (0.0, 1.0, 1.0))
    for name in ("long_arm", "short_arm", "thickness", "arm_width"):
        with pytest.raises(ValueError, match=f"{name} must be a finite length > 0"):
            sponge_l(**{name: np.nan})
    with pytest.raises(ValueError, match="pitch"):
        sponge_l(pitch=np.inf)


def test_a_cut_that_snaps_to_nothing_is_refused():
    # a 4 mm hole on a 1 cm grid used to vanish: the sponge came out without its hole
    with pytest.raises(ValueError, match="removes no voxel"):
        sponge_square_hole(hole_side=0.004)
    with pytest.raises(ValueError, match="removes no voxel"):
        voxel_sponge((0.2, 0.1, 0.04), 0.01, [RemoveBox((1.0, 1.0, 1.0), (2.0, 2.0, 2.0))])


def test_tet_mesh_refuses_nan_vertices_inverted_and_degenerate_tets_and_bad_indices():
    good = TetMesh.from_tets(TET, np.array([[0, 1, 2, 3]]))
    with pytest.raises(ValueError, match="NaN or inf"):
        TetMesh.from_tets(np.where(np.eye(4, 3) == 1, np.nan, TET), np.array([[0, 1, 2, 3]]))
    with pytest.raises(ValueError, match="NaN or inf"):
        TetMesh(vertices=np.full((4, 3), np.nan, np.float32), tets=good.tets, surface=good.surface)
    with pytest.raises(ValueError, match="inverted or degenerate"):
        TetMesh(vertices=good.vertices, tets=good.tets[:, [0, 2, 1, 3]], surface=good.surface)
    flat = TET.copy()
    flat[3] = [0.5, 0.5, 0.0]
    with pytest.raises(ValueError, match="degenerate"):
        TetMesh.from_tets(flat, np.array([[0, 1, 2, 3]]))
    with pytest.raises(ValueError, match="indices"):
        TetMesh(vertices=good.vertices, tets=good.tets + 1, surface=good.surface)
    with pytest.raises(ValueError, match="need vertices"):
        TetMesh(vertices=good.vertices, tets=good.tets[:, :3], surface=good.surface)
    moved = TetMesh(vertices=good.vertices + np.float32(1.0), tets=good.tets, surface=good.surface)
    assert moved.num_tets == 1  # a rigidly moved mesh (as the env's placement makes) is fine


def test_obstacles_and_gravity_must_be_finite():
    with pytest.raises(ValueError, match="table height must be finite"):
        TablePlane(np.nan)
    with pytest.raises(ValueError, match="finite"):
        StaticBox((np.nan, 0.0, 0.0), (0.01, 0.01, 0.01))
    with pytest.raises(ValueError, match="finite"):
        StaticBox((0.0, 0.0, 0.0), (np.inf, 0.01, 0.01))
    with pytest.raises(ValueError, match="gravity must be 3 finite numbers"):
        SoftBodySim(MESH, gravity=(0.0, 0.0, np.nan))


def turned(angle_degrees, axis=(0.0, 0.0, 1.0)):
    """IDENTITY turned by ``angle_degrees`` about ``axis``, the quaternion written as that turn (its sign
    says whether it is more than 180 degrees)."""
    half = np.radians(angle_degrees) / 2
    return np.concatenate([[0.0, 0.0, 0.0, np.cos(half)], np.sin(half) * np.asarray(axis)])


def signed_sim():
    sim = SoftBodySim(MESH, gravity=(0.0, 0.0, 0.0), settings=SolverSettings(signed_rotations=True))
    sim.add_grasp(MESH.end_nodes(axis=0, side=-1, width=0.015), IDENTITY)
    sim.add_grasp(MESH.end_nodes(axis=0, side=+1, width=0.015), IDENTITY)
    return sim


@pytest.mark.parametrize("angle", [270.0, 360.0, 181.0])
def test_a_turn_of_more_than_180_degrees_in_one_solve_is_refused_naming_grasp_angle_and_limit(angle):
    # before: 270 degrees landed at -90 (the short way) and 360 did nothing
    sim = signed_sim()
    before, poses, count = sim.positions, sim.grasp_poses, sim.solver.solve_count
    target = np.stack([IDENTITY, turned(angle, (1.0, 0.0, 0.0))])[None]
    with pytest.raises(ValueError, match=rf"grasp 1 \(env 0\) would turn {angle:.1f} degrees in one solve, more "
                                         r"than the limit of 180 degrees"):
        sim.solve(target)
    np.testing.assert_array_equal(sim.positions, before)
    np.testing.assert_array_equal(sim.grasp_poses, poses)
    assert sim.solver.solve_count == count  # a refused call is no solve


def test_a_large_turn_sent_in_steps_of_at_most_180_degrees_is_carried_out():
    sim = signed_sim()
    for angle in (90.0, 180.0, 270.0):  # 270 degrees in three solves
        status = sim.solve(np.stack([IDENTITY, turned(angle, (1.0, 0.0, 0.0))])[None])
        assert status.all_converged, status.message
    np.testing.assert_allclose(sim.grasp_poses[0, 1], turned(270.0, (1.0, 0.0, 0.0)), atol=1e-12)


def test_by_default_quaternion_signs_do_not_count_and_each_solve_turns_the_short_way():
    # (SAPIEN's convention: the env's IK targets and PhysX read-backs differ in sign for the same pose)
    by_sign, short_way = (SoftBodySim(MESH, gravity=(0.0, 0.0, 0.0)) for _ in range(2))
    for sim in (by_sign, short_way):
        sim.add_grasp(MESH.end_nodes(axis=0, side=-1, width=0.015), IDENTITY)
        sim.add_grasp(MESH.end_nodes(axis=0, side=+1, width=0.015), IDENTITY)
    assert by_sign.solve(np.stack([IDENTITY, turned(270.0, (1.0, 0.0, 0.0))])[None]).all_converged
    assert short_way.solve(np.stack([IDENTITY, turned(-90.0, (1.0, 0.0, 0.0))])[None]).all_converged
    np.testing.assert_allclose(by_sign.positions, short_way.positions, atol=1e-9)


def test_angles_and_quaternion_alignment():
    q90, q270 = turned(90.0)[3:], turned(270.0)[3:]
    assert np.degrees(rotation_angle(IDENTITY[3:], q270)) == pytest.approx(90.0)
    assert np.degrees(signed_rotation_angle(IDENTITY[3:], q270)) == pytest.approx(270.0)
    assert np.degrees(signed_rotation_angle(IDENTITY[3:], -IDENTITY[3:])) == pytest.approx(360.0)
    aligned = align_quaternions(np.stack([turned(270.0), turned(90.0)]), np.stack([IDENTITY, IDENTITY]))
    np.testing.assert_allclose(aligned[0, 3:], -q270)  # the same orientation, written as the -90 degree turn
    np.testing.assert_array_equal(aligned[1, 3:], q90)
    assert np.degrees(signed_rotation_angle(IDENTITY[3:], aligned[0, 3:])) == pytest.approx(90.0)
