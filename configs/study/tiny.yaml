# The smallest study, for tests and smoke runs (seconds a trial): Task A, two cheap controllers, 2 seeds, the oracle,
# no rendering, 0.5 s trials after 12 calibration motions; the FEM's per-step wall budget lifted to 30 s (a test
# must not fail because a loaded machine took more than the default 1 s for a solve).
name: tiny
axes:
  task: [slit_open]
  controller: [hold, pinv_p]
  perception: [oracle]
seeds: 2
seed: 0
overrides: [duration_s=0.5, calibration.samples=12, target_resamples=1, task.env_kwargs.obs_mode=state,
  task.env_kwargs.render_backend=none, +task.env_kwargs.fem_time_budget_s=30]
