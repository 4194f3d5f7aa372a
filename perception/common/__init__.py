"""Pieces every extractor plugin shares: the interface, the learned-extractor base, the PointNet++ backbone,
datasets, training and evaluation.

* :mod:`~perception.common.extractor`: :class:`KeypointExtractor`, the interface;
* :mod:`~perception.common.learned`: :class:`LearnedExtractor` (checkpoints, configs) and :class:`KeypointNet`;
* :mod:`~perception.common.pointnet2_backbone`, :mod:`~perception.common.keypoint_encoder`,
  :mod:`~perception.common.reconstruction_net`: the PointNet++ backbone, the keypoint encoder, the
  reconstruction network Key-Grid and its ablation share;
* :mod:`~perception.common.edges`: keypoint pairs;
* :mod:`~perception.common.dataset`, :mod:`~perception.common.training`, :mod:`~perception.common.metrics`,
  :mod:`~perception.common.comparison`: cloud datasets, self-supervised training, evaluation against
  ground-truth material points.

Point-cloud operations (farthest point sampling, kNN, ball query, Chamfer) are :mod:`dom_tasks.common.point_ops`,
shared with the env's cloud preparation. Nothing here registers a plugin.
"""
