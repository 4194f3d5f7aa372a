"""RL on the sponge tasks: a gymnasium view of a task for SB3 (:mod:`dom_tasks.rl.env`) and its training."""
