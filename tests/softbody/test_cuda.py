"""CPU and CUDA give the same equilibrium (runs where Warp sees a CUDA device; CI has none)."""

import numpy as np
import pytest
import warp as wp

from dom_tasks.softbody import SoftBodySim, TablePlane, sponge_slit

wp.init()
pytestmark = pytest.mark.skipif(wp.get_cuda_device_count() == 0,
                                reason="needs a CUDA device visible to Warp (none on this machine)")
IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])


def solve_on(device, num_envs):
    mesh = sponge_slit()
    sim = SoftBodySim(mesh, device=device, num_envs=num_envs, obstacles=(TablePlane(-0.01),))
    sim.add_grasp(mesh.end_nodes(axis=0, side=-1, width=0.02), IDENTITY)
    sim.add_grasp(mesh.end_nodes(axis=0, side=+1, width=0.02), IDENTITY)
    target = np.tile(np.stack([IDENTITY, IDENTITY]), (num_envs, 1, 1))
    target[:, 1, 0] = np.linspace(0.01, 0.03, num_envs)
    target[:, 1, 3:] = [np.cos(0.2), np.sin(0.2), 0.0, 0.0]
    status = sim.solve(target)
    return status, sim.positions


def test_cpu_and_cuda_agree():
    cpu_status, cpu = solve_on("cpu", 2)
    cuda_status, cuda = solve_on("cuda:0", 2)
    assert cpu_status.all_converged and cuda_status.all_converged, (cpu_status.message, cuda_status.message)
    scale = np.abs(cpu - sponge_slit().vertices).max()
    assert np.abs(cpu - cuda).max() < 1e-3 * scale
