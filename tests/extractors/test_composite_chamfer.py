"""Skeleton Merger's composite Chamfer distance against a direct per-point loop."""

import numpy as np
import torch

from perception.skeleton_merger.composite_chamfer import composite_chamfer


def reference(cloud, parts, activations, penalty):
    """Sequential definition: fidelity per part, then each cloud point spends its budget on the nearest parts."""
    fidelity = np.mean([a * np.mean([np.min(np.linalg.norm(cloud - q, axis=1)) for q in part])
                        for part, a in zip(parts, activations, strict=True)])
    coverage = uncovered = 0.0
    for x in cloud:
        distance = np.array([np.min(np.linalg.norm(part - x, axis=1)) for part in parts])
        budget = 1.0
        for e in np.argsort(distance, kind="stable"):
            share = min(budget, activations[e])
            coverage += share * distance[e]
            budget -= share
        uncovered += budget
    return fidelity + coverage / len(cloud) + penalty * uncovered / len(cloud)


def test_matches_the_sequential_definition_and_chunking_changes_nothing():
    rng = np.random.default_rng(2)
    cloud = rng.normal(size=(2, 20, 3))
    parts = rng.normal(size=(2, 7, 4, 3))
    activations = rng.uniform(0, 0.6, size=(2, 7))
    activations[1] *= 0.1  # too little budget: some of it stays uncovered
    expected = [reference(cloud[b], parts[b], activations[b], 5.0) for b in range(2)]
    args = [torch.from_numpy(v) for v in (cloud, parts, activations)]
    for chunk in (1, 3, 64):
        np.testing.assert_allclose(composite_chamfer(*args, uncovered_penalty=5.0, chunk=chunk).numpy(), expected,
                                   rtol=1e-6)


def test_gradient_reaches_parts_and_activations():
    cloud = torch.randn(1, 10, 3)
    parts = torch.randn(1, 3, 4, 3, requires_grad=True)
    activations = torch.full((1, 3), 0.2, requires_grad=True)
    composite_chamfer(cloud, parts, activations).sum().backward()
    assert parts.grad.abs().sum() > 0 and activations.grad.abs().sum() > 0
