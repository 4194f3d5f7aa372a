"""Sparsity pattern of the stiffness (Hessian) matrix: a ``warp.sparse`` BSR matrix of 3x3 blocks.

The matrix of ``num_envs`` sponges is block diagonal, one (N x N)-block copy per env (nodes ``env * N +
i``). The pattern is built once, with the map from each tet's 16 node pairs to their block slots, so that
assembly is a single kernel of atomic adds into ``matrix.values``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import warp as wp
import warp.sparse as wps


@dataclass
class HessianPattern:
    """A BSR matrix with its assembly maps.

    Attributes:
        matrix: (num_envs N) x (num_envs N) blocks of mat33d, values zero after construction.
        block_index: (M, 16) int32 slot in ``matrix.values`` of tet t's node pair (a, b) at [t, 4a + b],
            for env 0; env e adds ``e * blocks_per_env``.
        diag_index: (N,) int32 slot of node i's diagonal block, for env 0.
        blocks_per_env: number of block slots of one env.
    """

    matrix: wps.BsrMatrix
    block_index: wp.array
    diag_index: wp.array
    blocks_per_env: int


def build_hessian_pattern(tets: np.ndarray, num_nodes: int, num_envs: int, device) -> HessianPattern:
    """Pattern of the node-adjacency graph of ``tets`` (M, 4) for ``num_envs`` copies, on ``device``."""
    n = int(num_nodes)
    rows = np.repeat(tets.astype(np.int64), 4, axis=1)  # (M, 16): a-major
    cols = np.tile(tets.astype(np.int64), (1, 4))
    keys = rows * n + cols
    unique_keys = np.unique(keys)  # sorted by row, then column: CSR order
    per_env = len(unique_keys)
    block_index = np.searchsorted(unique_keys, keys).astype(np.int32)
    diag_index = np.searchsorted(unique_keys, np.arange(n) * (n + 1)).astype(np.int32)
    if not np.array_equal(unique_keys[diag_index], np.arange(n) * (n + 1)):
        raise ValueError("every node must belong to a tet")

    env_shift = (np.arange(num_envs, dtype=np.int64) * n)[:, None]
    all_rows = (unique_keys // n)[None] + env_shift
    all_cols = (unique_keys % n)[None] + env_shift
    matrix = wps.bsr_zeros(n * num_envs, n * num_envs, block_type=wp.mat33d, device=device)
    ones = np.broadcast_to(np.eye(3), (num_envs * per_env, 3, 3))
    wps.bsr_set_from_triplets(matrix, wp.array(all_rows.ravel().astype(np.int32), device=device),
                              wp.array(all_cols.ravel().astype(np.int32), device=device),
                              wp.array(np.ascontiguousarray(ones), dtype=wp.mat33d, device=device),
                              prune_numerical_zeros=False)
    columns = matrix.columns.numpy()[: num_envs * per_env]
    if matrix.nnz_sync() != num_envs * per_env or not np.array_equal(columns, all_cols.ravel()):
        raise RuntimeError("warp.sparse stored the Hessian pattern in an unexpected order")
    matrix.values.zero_()
    return HessianPattern(matrix, wp.array(block_index, dtype=wp.int32, device=device),
                          wp.array(diag_index, dtype=wp.int32, device=device), per_env)
