"""The committed RL policies (``models/rl/<task>/``, docs/rl.md): never trained on the held-out seeds, and the
Task A policy shapes the *default* sponge on them (it was trained on the coarse one).

The fast test runs the policy on the batched env (kinematic arms, the oracle's features); the slow one through
``tools/run.py experiment=oracle_rl`` (the ManiSkill env, rendering, the marker check), as docs/rl.md evaluates it.
"""

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from control_plugins.rl.checkpoint import load_checkpoint
from dom_experiments.config import CONFIG_DIR, register_resolvers
from dom_experiments.loop.runner import run_experiment
from dom_experiments.rl_training.batched_env import make_batched_policy_env
from dom_experiments.rl_training.export import trained_seeds
from dom_experiments.rl_training.reward import PolicyReward

register_resolvers()
MODELS = CONFIG_DIR.parent / "models" / "rl"
HELD_OUT = range(1000, 1005)
"""The evaluation seeds of docs/rl.md."""


@pytest.mark.parametrize("task", ["slit_open", "square_grab", "letter_shape"])
def test_a_committed_policy_never_saw_the_held_out_seeds(task):
    used = trained_seeds(MODELS / task)
    assert len(used) > 100, "the record holds the training episodes' seeds"
    assert not used & set(HELD_OUT)


def test_the_task_a_policy_shapes_the_default_sponge_on_held_out_seeds():
    policy = load_checkpoint(MODELS / "slit_open" / "policy")
    env = make_batched_policy_env("DOM-SlitOpen-v1", len(HELD_OUT), {}, HELD_OUT[0], policy.metadata.observation,
                                  PolicyReward(), max_episode_steps=100)  # {}: the default sponge (mesh_pitch 0.01)
    obs = env.reset()
    start = np.linalg.norm(obs[:, :18], axis=1)
    for _ in range(80):  # 8 s; oracle PPC converges in 3-4 s
        obs, _, dones, infos = env.step(np.stack([policy.action(o) for o in obs]))
        assert not dones.any()
    errors = np.array([info["error_norm"] for info in infos])
    assert np.all(errors < 0.5 * start), f"every env halves its error: {errors} m from {start} m"
    assert sum(info["is_success"] for info in infos) >= 3, f"the target: >= 3 of 5 succeed; errors {errors} m"


@pytest.mark.slow
def test_the_task_a_policy_succeeds_through_tools_run_on_a_held_out_seed(tmp_path):
    with initialize_config_dir(str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("experiment", overrides=["experiment=oracle_rl", "task=slit_open", "trials=1",
                                               f"seed={HELD_OUT[0]}"])
    summary = run_experiment(OmegaConf.to_container(cfg, resolve=True), tmp_path, progress=False)
    assert summary["summary"]["success_rate"]["mean"] == 1.0, summary["trials"]
