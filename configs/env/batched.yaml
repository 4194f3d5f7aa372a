# @package _global_
# tools/train_rl.py: n_envs sponges in one BatchedSpongeEnv (oracle features, kinematic arms); the schema's default
# (dom_experiments/rl_training/schema.py), chosen by name here so that `env=batched` reads as `env=real` does.
env: batched
