"""RL training on the sponge tasks: a gymnasium view of a task for SB3 (:mod:`.env`) and its training.

The policy it trains is the ``rl`` controller plugin (:mod:`control_plugins.rl`)."""
