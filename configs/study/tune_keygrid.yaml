# Tuning on the Key-Grid pipeline (issue 37): every method gets the same budget, 6 configurations of its own
# constants, each run on the tuning seeds 0-4 of every task; per task and method the declared rule chooses one
# (tuning.json, tuning.md beside the table; docs/study.md, "Tuning: one budget for every method"). Configuration 0
# of each method is its defaults (the paper's constants for ppc, the authors' for gmlc and gdoom). An evaluation on
# other seeds runs the choice: python tools/study.py study=table3_keygrid_tuned study.tuned=<this study's dir>
name: tune_keygrid
axes:
  task: [slit_open, square_grab, letter_shape]
seeds: 5
seed: 0
# fem_time_budget_s: a FEM solve may take 30 s of wall time before it counts as failed (workers on a loaded CPU)
overrides: [experiment=keygrid_paper_ppc, +task.env_kwargs.fem_time_budget_s=30]
tune:
  configurations: 6
  rule: success_then_error  # the most ground-truth successes of the 5 seeds, then the lowest mean true error (cm)
  methods:
    ppc:  # damping m/rad, kz m^2/s, k1 1/s, prediction_step: the composite step on the RBF weights (0: off)
      - [controller=ppc]  # the paper's constants (Table I; the controller's defaults)
      - [controller=ppc, controller.damping=0.05, controller.kz=1.0e-4, controller.prediction_step=0.5]  # the keygrid preset
      - [controller=ppc, controller.damping=0.05, controller.kz=1.0e-4]  # ppc_conditioned: the preset without the composite step
      - [controller=ppc, controller.damping=0.02, controller.kz=1.0e-4, controller.prediction_step=0.5]
      - [controller=ppc, controller.damping=0.1, controller.kz=1.0e-4, controller.prediction_step=0.5]
      - [controller=ppc, controller.damping=0.05, controller.kz=1.0e-4, controller.prediction_step=0.5, controller.k1=1.0]
    gmlc:  # gain 1/s, lambda_gain (m/rad)^2 per m, window_time s, prediction_step per iteration in (0, 2)
      - [controller=gmlc]  # the authors' constants (the controller's defaults)
      - [controller=gmlc, controller.gain=0.5]
      - [controller=gmlc, controller.gain=2.0]
      - [controller=gmlc, controller.lambda_gain=0.3]
      - [controller=gmlc, controller.window_time=4.0]
      - [controller=gmlc, controller.prediction_step=0.5]
    gdoom:  # MPPI: noise rad/s, temperature (relative to the cost spread), horizon steps, control_cost m^2/(rad/s)^2
      - [controller=gdoom]  # the defaults (the task's trained model, models/gdoom/<task>.pt)
      - [controller=gdoom, controller.noise=0.03]
      - [controller=gdoom, controller.noise=0.0075]
      - [controller=gdoom, controller.temperature=0.03]
      - [controller=gdoom, controller.horizon=12]
      - [controller=gdoom, controller.control_cost=1.0e-3]
