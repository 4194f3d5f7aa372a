# The study's overhead and speed-up measurement (docs/study.md): Task A, PPC and GMLC, 2 seeds, the oracle, the
# experiment defaults (camera point clouds, 100 calibration motions) with 8 s trials. Against the same trials one
# after another: python tools/run.py controller=<ppc|gmlc> trials=2 duration_s=8
name: bench
axes:
  task: [slit_open]
  controller: [ppc, gmlc]
  perception: [oracle]
seeds: 2
seed: 0
overrides: [duration_s=8]
