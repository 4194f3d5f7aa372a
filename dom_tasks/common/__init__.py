"""Leaf helpers every layer may import: they import numpy / torch only and configure nothing.

* :mod:`~dom_tasks.common.registry`: the name -> factory registry both plugin families build on;
* :mod:`~dom_tasks.common.point_ops`: batched point-cloud operations (farthest point sampling, kNN, ball
  query, Chamfer), for the env's material points, the cloud preparation and the extractors;
  :mod:`~dom_tasks.common.point_kernels` their Warp CPU kernels, imported on first CPU use;
* :mod:`~dom_tasks.common.plain`: config values as plain Python containers;
* :mod:`~dom_tasks.common.joints`: the dual arm's joint count.
"""
