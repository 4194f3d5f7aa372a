"""Per-node Warp kernels of the Newton solver: gravity, grasp targets, Dirichlet rows, residual norms, the
line-search update, linear combinations and per-env selection (:class:`NodeOps` launches the last three).
Flat node arrays hold env e's node i at ``e * num_nodes + i``; ``fixed`` (N,) int32 is 1 on grasped
(kinematic) nodes, shared by all envs.
Units: metres, newtons, joules.
"""

from __future__ import annotations

import numpy as np
import warp as wp

from dom_tasks.softbody.launcher import HostArray, Launcher


@wp.func
def rotate_wxyz(q: wp.vec4d, v: wp.vec3d):
    """Rotate v by the unit quaternion q = (w, x, y, z)."""
    u = wp.vec3d(q[1], q[2], q[3])
    t = wp.cross(u, v) * wp.float64(2.0)
    return v + t * q[0] + wp.cross(u, t)


@wp.kernel
def gravity_kernel(x: wp.array(dtype=wp.vec3d), mass: wp.array(dtype=wp.float64), gravity: wp.vec3d,
                   num_nodes: int, gradient_in: wp.array(dtype=wp.vec3d), gradient: wp.array(dtype=wp.vec3d),
                   energy: wp.array(dtype=wp.float64)):
    """gradient = gradient_in - m g per node; adds the gravity potential -m g.x to ``energy`` (num_envs,)."""
    tid = wp.tid()
    env = tid // num_nodes
    m = mass[tid - env * num_nodes]
    gradient[tid] = gradient_in[tid] - m * gravity
    wp.atomic_add(energy, env, -m * wp.dot(gravity, x[tid]))


@wp.kernel
def grasp_step_kernel(x: wp.array(dtype=wp.vec3d), poses: wp.array2d(dtype=wp.float64),
                      grasp_node: wp.array(dtype=wp.int32), grasp_of_node: wp.array(dtype=wp.int32),
                      local: wp.array(dtype=wp.vec3d), num_nodes: int, num_grasps: int,
                      step: wp.array(dtype=wp.vec3d), max_step: wp.array(dtype=wp.float64)):
    """For grasped node k of env e (thread e * K + k): its target p + R(q) local (pose row e * G + g,
    position then wxyz quaternion), ``step`` = target - x at that node, and the env's largest |step|
    into ``max_step`` (num_envs,) (atomic max: initialise to zero)."""
    tid = wp.tid()
    num_grasp_nodes = grasp_node.shape[0]
    env = tid // num_grasp_nodes
    k = tid - env * num_grasp_nodes
    row = env * num_grasps + grasp_of_node[k]
    p = wp.vec3d(poses[row, 0], poses[row, 1], poses[row, 2])
    q = wp.vec4d(poses[row, 3], poses[row, 4], poses[row, 5], poses[row, 6])
    node = env * num_nodes + grasp_node[k]
    d = p + rotate_wxyz(q, local[tid]) - x[node]
    step[node] = d
    wp.atomic_max(max_step, env, wp.length(d))


@wp.kernel
def newton_rhs_kernel(gradient: wp.array(dtype=wp.vec3d), lift: wp.array(dtype=wp.vec3d),
                      step: wp.array(dtype=wp.vec3d), fixed: wp.array(dtype=wp.int32), num_nodes: int,
                      rhs: wp.array(dtype=wp.vec3d)):
    """Right-hand side of the Newton system: -gradient + lift on free nodes, the prescribed step on fixed
    nodes (whose rows are identity)."""
    tid = wp.tid()
    if fixed[tid % num_nodes] == 1:
        rhs[tid] = step[tid]
    else:
        rhs[tid] = lift[tid] - gradient[tid]


@wp.kernel
def fixed_diagonal_kernel(fixed: wp.array(dtype=wp.int32), diag_index: wp.array(dtype=wp.int32),
                          num_nodes: int, blocks_per_env: int, values: wp.array(dtype=wp.mat33d)):
    """Identity diagonal blocks on fixed nodes' rows (their off-diagonal blocks are never assembled)."""
    tid = wp.tid()
    env = tid // num_nodes
    i = tid - env * num_nodes
    if fixed[i] == 1:
        values[diag_index[i] + env * blocks_per_env] = wp.identity(n=3, dtype=wp.float64)


@wp.kernel
def residual_norms_kernel(gradient: wp.array(dtype=wp.vec3d), elastic_gradient: wp.array(dtype=wp.vec3d),
                          mass: wp.array(dtype=wp.float64), gravity: wp.vec3d,
                          fixed: wp.array(dtype=wp.int32), num_nodes: int,
                          norms: wp.array2d(dtype=wp.float64)):
    """Per env (rows of ``norms`` (num_envs, 3), zero-initialised): sum over free nodes of |gradient|^2,
    over all nodes of |elastic force|^2 and of |m g|^2."""
    tid = wp.tid()
    env = tid // num_nodes
    i = tid - env * num_nodes
    if fixed[i] == 0:
        wp.atomic_add(norms, env, 0, wp.length_sq(gradient[tid]))
    wp.atomic_add(norms, env, 1, wp.length_sq(elastic_gradient[tid]))
    wp.atomic_add(norms, env, 2, wp.length_sq(mass[i] * gravity))


@wp.kernel
def directional_derivative_kernel(gradient: wp.array(dtype=wp.vec3d), direction: wp.array(dtype=wp.vec3d),
                                  fixed: wp.array(dtype=wp.int32), num_nodes: int,
                                  out: wp.array(dtype=wp.float64)):
    """out[env] += gradient . direction over the env's free nodes (zero-initialised)."""
    tid = wp.tid()
    env = tid // num_nodes
    if fixed[tid - env * num_nodes] == 0:
        wp.atomic_add(out, env, wp.dot(gradient[tid], direction[tid]))


@wp.kernel
def line_step_kernel(x: wp.array(dtype=wp.vec3d), direction: wp.array(dtype=wp.vec3d),
                     alpha: wp.array(dtype=wp.float64), num_nodes: int, out: wp.array(dtype=wp.vec3d)):
    """out = x + alpha[env] * direction."""
    tid = wp.tid()
    out[tid] = x[tid] + alpha[tid // num_nodes] * direction[tid]


@wp.kernel
def mix_kernel(rows: wp.array2d(dtype=wp.vec3d), weights: wp.array2d(dtype=wp.float64), num_nodes: int,
               out: wp.array(dtype=wp.vec3d)):
    """out = sum_w weights[env, w] * rows[w] over the (W, num_envs * N) ``rows``."""
    tid = wp.tid()
    env = tid // num_nodes
    total = wp.vec3d()
    for w in range(rows.shape[0]):
        total += weights[env, w] * rows[w, tid]
    out[tid] = total


@wp.kernel
def select_envs_kernel(source: wp.array(dtype=wp.vec3d), take: wp.array(dtype=wp.int32), num_nodes: int,
                       dest: wp.array(dtype=wp.vec3d)):
    """dest = source on the envs where take[env] == 1."""
    tid = wp.tid()
    if take[tid // num_nodes] == 1:
        dest[tid] = source[tid]


class NodeOps:
    """The launchers of the per-node updates on one model's flat node arrays (num_envs * num_nodes,) vec3d,
    their per-env factors in :class:`~dom_tasks.softbody.launcher.HostArray` buffers and their launches
    replayed by ``launch`` (a :class:`~dom_tasks.softbody.launcher.Launcher`)."""

    def __init__(self, num_envs: int, num_nodes: int, launch: Launcher):
        self.num_envs, self.num_nodes, self.launch = num_envs, num_nodes, launch
        device = launch.device
        self._alpha = HostArray(num_envs, wp.float64, device)
        self._take = HostArray(num_envs, wp.int32, device)

    def line_step(self, x: wp.array, direction: wp.array, alpha, out: wp.array) -> None:
        """``out = x + alpha[env] * direction``, ``alpha`` (num_envs,) float64 (or a scalar for all)."""
        self.launch(line_step_kernel, x.shape[0], [x, direction, self._alpha.write(alpha), self.num_nodes, out])

    def mix(self, rows: wp.array, weights: HostArray, out: wp.array) -> None:
        """``out = sum_w weights[env, w] * rows[w]``: ``rows`` (W, num_envs * N) vec3d, ``weights`` a
        (num_envs, W) float64 :class:`~dom_tasks.softbody.launcher.HostArray` (written by the caller)."""
        self.launch(mix_kernel, out.shape[0], [rows, weights.array, self.num_nodes, out])

    def select_envs(self, source: wp.array, take: np.ndarray, dest: wp.array) -> None:
        """``dest = source`` on the envs where ``take`` (num_envs,) bool is set."""
        self.launch(select_envs_kernel, source.shape[0], [source, self._take.write(take), self.num_nodes, dest])
