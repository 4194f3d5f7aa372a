"""The reward of a step that ends its episode on a failed FEM solve, for RL.

The sponge env ends an episode on a failed solve with the usual reward (:mod:`dom_tasks.tasks.sponge_env`), which
an agent learns to exploit: with a reward of minus the error per step, an episode that ends early costs less than
one that runs to its time limit (PPO on the batched env ended 45 of its first 66 Task A episodes so, its evaluation
return rising for it). :func:`failed_solve_reward` charges the rest of the episode at the error it failed at.
"""

from __future__ import annotations


def failed_solve_reward(reward: float, error_norm: float, steps_left: int) -> float:
    """``reward`` of the failed step (the env's) minus ``error_norm`` (m) for each of the ``steps_left`` control
    steps to the episode's time limit: what staying at that error would have cost, so that breaking the solver never
    pays."""
    if steps_left < 0 or error_norm < 0:
        raise ValueError(f"need steps_left >= 0 and error_norm >= 0, got {steps_left}, {error_norm}")
    return reward - error_norm * steps_left
