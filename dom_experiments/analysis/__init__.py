"""Analysis: references and diagnostics that judge the loop, above the plugins.

* :mod:`~dom_experiments.analysis.analytic_plant` — a known smooth plant ``p = f(q)`` of two UR3s holding a strip,
  with its exact Jacobian, for testing and benchmarking controllers without a simulator (the tests,
  ``tools/bench_controller.py`` and ``tools/train_gdoom.py --analytic-plant`` use it).
"""
