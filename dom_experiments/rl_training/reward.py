"""The reward an RL policy is trained on, and when its episode ends: :class:`PolicyReward`.

What success means is the task's (the ground-truth ROI error below its threshold); the reward only shapes the way
there. Per control step that ends at ground-truth ROI error ``||e_true||`` (m) and began at ``||e_before||``::

    r = -error_weight * ||e_true|| + progress_weight * (||e_before|| - ||e_true||) + success_bonus * [success]

and a step that ends its episode on a failed FEM solve is charged the rest of the episode at the error it failed
at (:func:`failed_solve_reward`). The env's own dense reward is the same with both weights 1 (the sponge tasks'
``compute_dense_reward``) and ``progress_weight`` 0; the wrappers compute it here so the weights are config.
The default ``progress_weight`` 100 makes a 1 mm fall of the error worth 0.1, the error term's size at 10 cm.

``progress_weight`` rewards each step's own effect. A 10 Hz step at the speed limit moves the features ~1 mm, so
under the error term alone the actions' returns differ by ~1e-3 per step against values of ~5 (a 100-step episode
at ~5 cm): the critic has to learn a tiny difference. The progress term puts it in the step's reward. It is
potential-based shaping (Ng et al. 1999) with the potential ``-progress_weight * ||e||``: with discount ``gamma``,
``k (||e_before|| - ||e||) = [gamma * Phi(after) - Phi(before)] - (1 - gamma) k ||e||``, so the optimal policy is
that of the error term alone with weight ``error_weight + (1 - gamma) * progress_weight``: still minus the error,
and success means what it meant. A step where the stage switches (its target changes) or the solve fails has no
progress term.

``terminate_on_success`` (default False): the tasks end an episode at its first successful step, so a policy
never sees what follows and need not stop there, while a trial (``tools/run.py``) runs until the success has been
*held* (``hold_s``). With False an episode runs to its time limit (ended early only by a failed solve), and every
step at success earns the bonus: the policy learns to get there and stay.
"""

from __future__ import annotations

from dataclasses import dataclass

from dom_tasks.common.checks import require


@dataclass
class PolicyReward:
    """The training reward (see the module); also the ``reward`` group of ``tools/train_rl.py``'s schema.

    Attributes:
        error_weight: >= 0, reward per metre of ground-truth ROI error norm, per step (charged as a loss).
        progress_weight: >= 0, reward per metre the error norm fell in the step (see the module).
        success_bonus: >= 0, reward of a step that ends in success.
        terminate_on_success: end the episode at its first successful step (the tasks' episodes), or (False) run
            it to its time limit.
    """

    error_weight: float = 1.0
    progress_weight: float = 100.0
    success_bonus: float = 1.0
    terminate_on_success: bool = False

    def __post_init__(self):
        for name in ("error_weight", "progress_weight", "success_bonus"):
            value = getattr(self, name)
            require(name, value, isinstance(value, (int, float)) and value >= 0, "a number >= 0", "PolicyReward")

    def step(self, error_norm: float, success: bool, error_before: float | None = None) -> float:
        """The reward of a step that ends at ground-truth error ``error_norm`` (m), in success or not, and began at
        ``error_before`` (m; None: no progress term, e.g. the stage switched)."""
        progress = 0.0 if error_before is None else self.progress_weight * (error_before - error_norm)
        return -self.error_weight * error_norm + progress + self.success_bonus * float(success)

    def failed_step(self, error_norm: float, steps_left: int) -> float:
        """The reward of a step whose solve failed at ``error_norm`` (m), ``steps_left`` steps before the time
        limit: :func:`failed_solve_reward` of :meth:`step`, at this reward's ``error_weight``."""
        return failed_solve_reward(self.step(error_norm, False), self.error_weight * error_norm, steps_left)


def failed_solve_reward(reward: float, error_norm: float, steps_left: int) -> float:
    """``reward`` of the failed step minus ``error_norm`` (m) for each of the ``steps_left`` control steps to the
    episode's time limit: what staying at that error would have cost, so that breaking the solver never pays.

    Why: with a reward of minus the error per step, an episode that ends early costs less than one that runs to its
    time limit, which an agent learns to exploit (PPO on the batched env ended 45 of its first 66 Task A episodes on
    a failed solve, its evaluation return rising for it)."""
    if steps_left < 0 or error_norm < 0:
        raise ValueError(f"need steps_left >= 0 and error_norm >= 0, got {steps_left}, {error_norm}")
    return reward - error_norm * steps_left
