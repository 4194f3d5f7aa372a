"""Warp kernels of the Stable Neo-Hookean elastic energy (see :mod:`dom_tasks.softbody.material`).

Every kernel runs over ``num_envs * num_tets`` threads: thread ``tid`` handles tet ``tid % num_tets`` of
env ``tid // num_tets``, whose nodes live at ``env * num_nodes + tet[k]`` of the flat position arrays.
Arrays: ``x`` (num_envs * N,) vec3d positions (m), ``tets`` (M,) vec4i, ``dm_inv`` (M,) mat33d inverse rest
edge matrices (1/m), ``rest_volume`` (M,) float64 (m^3). Energies are J, forces N, stiffnesses N/m.

The per-tet Hessian is projected to positive semi-definite through the analytic eigensystem of Smith et
al. (2018): with F = U diag(s) V^T (U, V rotations), the 9x9 Hessian d2psi/dF2 has six twist/flip
eigenmatrices U (e_i e_j^T -+ e_j e_i^T) V^T / sqrt 2 with eigenvalues mu (1 - 1/(I_C+1)) +- lam (J - alpha) s_k
and three scaling modes U diag(v) V^T from a 3x3 symmetric eigenproblem; negative eigenvalues are clamped
(what Newton's steps need: a descent direction). With ``projected`` 0 the same eigensystem gives the exact
Hessian instead (negative eigenvalues kept), what the equilibrium's derivatives need
(:mod:`dom_tasks.softbody.jacobian`).
"""

from __future__ import annotations

import warp as wp

mat93d = wp.types.matrix(shape=(9, 3), dtype=wp.float64)
vec9d = wp.types.vector(length=9, dtype=wp.float64)

_HALF = wp.constant(wp.float64(0.5))
_ONE = wp.constant(wp.float64(1.0))
_TWO = wp.constant(wp.float64(2.0))
_THREE = wp.constant(wp.float64(3.0))
_FOUR = wp.constant(wp.float64(4.0))
_ZERO = wp.constant(wp.float64(0.0))
_INV_SQRT2 = wp.constant(wp.float64(0.7071067811865476))


@wp.func
def deformation_gradient(x: wp.array(dtype=wp.vec3d), base: int, tet: wp.vec4i, dm_inv: wp.mat33d):
    """F = Ds Dm^-1 of one tet, Ds = [x1 - x0, x2 - x0, x3 - x0]."""
    x0 = x[base + tet[0]]
    ds = wp.matrix_from_cols(x[base + tet[1]] - x0, x[base + tet[2]] - x0, x[base + tet[3]] - x0)
    return ds * dm_inv


@wp.func
def snh_energy_density(f: wp.mat33d, mu: wp.float64, lam: wp.float64, alpha: wp.float64):
    """psi(F), J/m^3, shifted by a constant so that psi(I) = 0."""
    ic = wp.ddot(f, f)
    dj = wp.determinant(f) - alpha
    rest = _ONE - alpha
    volumetric = _HALF * lam * (dj * dj - rest * rest)
    return _HALF * mu * (ic - _THREE) + volumetric - _HALF * mu * wp.log((ic + _ONE) / _FOUR)


@wp.func
def cofactor(f: wp.mat33d):
    """dJ/dF = cof(F), columns f1 x f2, f2 x f0, f0 x f1."""
    ft = wp.transpose(f)
    return wp.matrix_from_cols(wp.cross(ft[1], ft[2]), wp.cross(ft[2], ft[0]), wp.cross(ft[0], ft[1]))


@wp.func
def snh_stress(f: wp.mat33d, mu: wp.float64, lam: wp.float64, alpha: wp.float64):
    """First Piola-Kirchhoff stress P = dpsi/dF, Pa."""
    ic = wp.ddot(f, f)
    return mu * (_ONE - _ONE / (ic + _ONE)) * f + lam * (wp.determinant(f) - alpha) * cofactor(f)


@wp.func
def node_gradient_rows(dm_inv: wp.mat33d):
    """Rows r_a (a = 0..3) with dF/dx_a = I (x) r_a: r_1..r_3 are the rows of Dm^-1, r_0 = -(r_1+r_2+r_3)."""
    r1 = dm_inv[0]
    r2 = dm_inv[1]
    r3 = dm_inv[2]
    return -(r1 + r2 + r3), r1, r2, r3


@wp.func
def mode_rows(c: wp.float64, q: wp.mat33d, r0: wp.vec3d, r1: wp.vec3d, r2: wp.vec3d, r3: wp.vec3d):
    """The nodal directions c Q r_a (a = 0..3) of eigenmatrix Q weighted by c: one row of each B_a."""
    return c * (q * r0), c * (q * r1), c * (q * r2), c * (q * r3)


@wp.func
def mode_weight(volume: wp.float64, eigenvalue: wp.float64, projected: int):
    """sqrt(volume * max(eigenvalue, 0)) if ``projected``, else sqrt(volume * |eigenvalue|) (its sign is
    :func:`mode_sign`'s)."""
    if projected != 0:
        return wp.sqrt(volume * wp.max(eigenvalue, _ZERO))
    return wp.sqrt(volume * wp.abs(eigenvalue))


@wp.func
def mode_sign(eigenvalue: wp.float64):
    """-1 for a negative eigenvalue, else 1."""
    if eigenvalue < _ZERO:
        return -_ONE
    return _ONE


@wp.func
def snh_hessian_factors(f: wp.mat33d, dm_inv: wp.mat33d, volume: wp.float64, mu: wp.float64, lam: wp.float64,
                        alpha: wp.float64, projected: int):
    """B_0..B_3, (9, 3) each, of the tet's Hessian of volume * psi, and the modes' signs (9,): its 3x3 block
    between nodes a and b is K_ab = B_a^T diag(signs) B_b (N/m). Row m of B_a is w_m Q_m r_a for eigenmatrix
    Q_m of eigenvalue lam_m (the module's eigensystem), sign_m its sign; with ``projected`` (1) the
    PSD-projected Hessian, w_m = sqrt(volume * max(lam_m, 0)) (every sign then counts as 1: K_ab = B_a^T B_b),
    else the exact one, w_m = sqrt(volume * |lam_m|). The 12x12 Hessian is never formed: assembling the 16
    blocks from the factors costs 16 (3x9)(9x3) products instead of forming W^T diag(lam) W and cutting it
    into blocks. On the slit sponge (5,760 tets, one core) the assembly takes 15 ms, of which Warp's ``svd3`` and
    ``eig3`` over the tets take 5 and 4.4 ms (``tools/bench_softbody.py --parts``)."""
    u = wp.mat33d()
    s = wp.vec3d()
    v = wp.mat33d()
    wp.svd3(f, u, s, v)
    ic = wp.ddot(f, f)
    j = wp.determinant(f)
    shear = mu * (_ONE - _ONE / (ic + _ONE))
    pressure = lam * (j - alpha)
    c = wp.vec3d(s[1] * s[2], s[0] * s[2], s[0] * s[1])
    a = wp.outer(s, s) * (_TWO * mu / ((ic + _ONE) * (ic + _ONE))) + wp.outer(c, c) * lam
    a = a + wp.diag(wp.vec3d(shear, shear, shear))
    a[0, 1] = a[0, 1] + pressure * s[2]
    a[1, 0] = a[1, 0] + pressure * s[2]
    a[0, 2] = a[0, 2] + pressure * s[1]
    a[2, 0] = a[2, 0] + pressure * s[1]
    a[1, 2] = a[1, 2] + pressure * s[0]
    a[2, 1] = a[2, 1] + pressure * s[0]
    evec, evals = wp.eig3(a)
    r0, r1, r2, r3 = node_gradient_rows(dm_inv)
    ut = wp.transpose(u)
    vt = wp.transpose(v)
    b0 = mat93d()
    b1 = mat93d()
    b2 = mat93d()
    b3 = mat93d()
    signs = vec9d()
    for m in range(3):  # the scaling modes U diag(v_m) V^T
        q = u * wp.diag(wp.vec3d(evec[0, m], evec[1, m], evec[2, m])) * vt
        w0, w1, w2, w3 = mode_rows(mode_weight(volume, evals[m], projected), q, r0, r1, r2, r3)
        signs[m] = mode_sign(evals[m])
        b0[m] = w0
        b1[m] = w1
        b2[m] = w2
        b3[m] = w3
    for k in range(3):  # the twist and flip modes
        i = (k + 1) % 3
        jj = (k + 2) % 3
        uv = wp.outer(ut[i], vt[jj])
        vu = wp.outer(ut[jj], vt[i])
        twist = shear + pressure * s[k]
        w0, w1, w2, w3 = mode_rows(mode_weight(volume, twist, projected), (uv - vu) * _INV_SQRT2, r0, r1, r2, r3)
        signs[3 + k] = mode_sign(twist)
        b0[3 + k] = w0
        b1[3 + k] = w1
        b2[3 + k] = w2
        b3[3 + k] = w3
        flip = shear - pressure * s[k]
        w0, w1, w2, w3 = mode_rows(mode_weight(volume, flip, projected), (uv + vu) * _INV_SQRT2, r0, r1, r2, r3)
        signs[6 + k] = mode_sign(flip)
        b0[6 + k] = w0
        b1[6 + k] = w1
        b2[6 + k] = w2
        b3[6 + k] = w3
    return b0, b1, b2, b3, signs


@wp.func
def hessian_factor(b0: mat93d, b1: mat93d, b2: mat93d, b3: mat93d, a: int):
    """B_a of :func:`snh_hessian_factors`' four."""
    if a == 0:
        return b0
    if a == 1:
        return b1
    if a == 2:
        return b2
    return b3


@wp.func
def signed_rows(b: mat93d, signs: vec9d):
    """diag(signs) b: the rows of a factor (9, 3) times their modes' signs (9,)."""
    out = mat93d()
    for m in range(9):
        out[m] = signs[m] * b[m]
    return out


@wp.kernel
def elastic_energy_kernel(x: wp.array(dtype=wp.vec3d), tets: wp.array(dtype=wp.vec4i),
                          dm_inv: wp.array(dtype=wp.mat33d), rest_volume: wp.array(dtype=wp.float64),
                          mu: wp.float64, lam: wp.float64, alpha: wp.float64, num_tets: int, num_nodes: int,
                          active: wp.array(dtype=wp.int32), energy: wp.array(dtype=wp.float64),
                          min_volume_ratio: wp.array(dtype=wp.float64)):
    """Adds each env's elastic energy (J) to ``energy`` (num_envs,) and its smallest J = V / V0 to
    ``min_volume_ratio`` (num_envs,) (an atomic min: initialise it large), in the envs whose ``active``
    (num_envs,) is not 0 (the others' entries are left as they are)."""
    tid = wp.tid()
    env = tid // num_tets
    if active[env] == 0:
        return
    t = tid - env * num_tets
    f = deformation_gradient(x, env * num_nodes, tets[t], dm_inv[t])
    wp.atomic_add(energy, env, rest_volume[t] * snh_energy_density(f, mu, lam, alpha))
    wp.atomic_min(min_volume_ratio, env, wp.determinant(f))


@wp.kernel
def elastic_gradient_hessian_kernel(x: wp.array(dtype=wp.vec3d), tets: wp.array(dtype=wp.vec4i),
                                    dm_inv: wp.array(dtype=wp.mat33d),
                                    rest_volume: wp.array(dtype=wp.float64), mu: wp.float64,
                                    lam: wp.float64, alpha: wp.float64, num_tets: int, num_nodes: int,
                                    fixed: wp.array(dtype=wp.int32), block_index: wp.array2d(dtype=wp.int32),
                                    blocks_per_env: int, active: wp.array(dtype=wp.int32),
                                    hessian_envs: wp.array(dtype=wp.int32), projected: int,
                                    prescribed_step: wp.array(dtype=wp.vec3d),
                                    gradient: wp.array(dtype=wp.vec3d), values: wp.array(dtype=wp.mat33d),
                                    lift: wp.array(dtype=wp.vec3d)):
    """Accumulates the elastic gradient (N) at every node into ``gradient``, the Hessian blocks (PSD-projected
    with ``projected`` 1, exact with 0: :func:`snh_hessian_factors`) between free nodes into the BSR
    ``values`` (block of tet t's nodes (a, b) at ``block_index[t, 4a + b] + env * blocks_per_env``) and, for
    free nodes a, ``-sum_b K_ab d_b`` into ``lift``, where ``prescribed_step`` d is the motion of the fixed
    nodes (zero on free nodes). With ``hessian_envs`` (num_envs,) 0 for env e, only the gradient is computed
    there; with ``active`` (num_envs,) 0, nothing."""
    tid = wp.tid()
    env = tid // num_tets
    if active[env] == 0:
        return
    t = tid - env * num_tets
    base = env * num_nodes
    tet = tets[t]
    f = deformation_gradient(x, base, tet, dm_inv[t])
    p = snh_stress(f, mu, lam, alpha) * rest_volume[t]
    r0, r1, r2, r3 = node_gradient_rows(dm_inv[t])
    wp.atomic_add(gradient, base + tet[0], p * r0)
    wp.atomic_add(gradient, base + tet[1], p * r1)
    wp.atomic_add(gradient, base + tet[2], p * r2)
    wp.atomic_add(gradient, base + tet[3], p * r3)
    if hessian_envs[env] == 0:
        return
    b0, b1, b2, b3, signs = snh_hessian_factors(f, dm_inv[t], rest_volume[t], mu, lam, alpha, projected)
    # -K d = -sum_b B_a^T diag(signs) (B_b d_b): the weighted mode amplitudes of the prescribed step first
    amplitudes = (b0 * prescribed_step[base + tet[0]] + b1 * prescribed_step[base + tet[1]]
                  + b2 * prescribed_step[base + tet[2]] + b3 * prescribed_step[base + tet[3]])
    if projected == 0:
        amplitudes = wp.cw_mul(signs, amplitudes)
    for a in range(4):
        if fixed[tet[a]] == 0:
            ba = hessian_factor(b0, b1, b2, b3, a)
            bat = wp.transpose(ba)
            wp.atomic_sub(lift, base + tet[a], bat * amplitudes)
            for b in range(4):
                if fixed[tet[b]] == 0:
                    bb = hessian_factor(b0, b1, b2, b3, b)
                    if projected == 0:
                        bb = signed_rows(bb, signs)
                    wp.atomic_add(values, block_index[t, 4 * a + b] + env * blocks_per_env, bat * bb)
