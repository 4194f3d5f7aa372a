"""The RL baseline: an SB3 policy (PPO or SAC) acting through the Controller interface.

Selected by ``controller=rl controller.checkpoint=<run dir>/best``. :mod:`.features` is the policy's
observation and action convention, :mod:`.checkpoint` the checkpoint format, :mod:`.policy` the plugin.
Training drives the task env through perception, which a plugin may not import, so it lives in the
experiment layer (:mod:`dom_experiments.rl_training`, ``tools/train_rl.py``).
"""

from control_plugins.rl.policy import RLController

__all__ = ["RLController"]
