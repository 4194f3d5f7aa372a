# keygrid_fast fine-tuned with the sampling-consistency term (README "Sampling consistency"): the committed
# keygrid_fast model of the task, 300 more steps with train.consistency_weight=5 on data with subsets, e.g.
#   python tools/train_perception.py dataset=data/<task>/train.npz perception=keygrid_fast
#     perception.weights=models/perception/keygrid_fast_<task>.pt train.steps=300 train.consistency_weight=5
defaults:
  - keygrid_fast
  - _self_
weights: ${dom_model_weights:${perception.model},${task.name},models/perception/keygrid_fast_consistency_${task.name}.pt}
