# Key-Grid (Hou et al., NeurIPS 2024): the paper's extractor. Every argument of perception.keygrid.KeyGridExtractor
# and its network KeyGridNet, typed and with its default (the paper's sizes), comes from their signatures
# (schema/perception/keygrid); this file holds only what differs. Options:
#   perception_sizes@perception=paper|compact|fast  the network's size (configs/perception_sizes/: the encoder and
#                                                    this family's decoder at that size); paper: the defaults
#   perception.model=<name>   a trained model of models/perception/manifest.json (its file of the task), e.g.
#                             perception=keygrid perception_sizes@perception=fast perception.model=keygrid_fast
#   perception.weights=<file> a checkpoint by path (tools/train_perception.py writes <run dir>/extractor.pt)
# Train with python tools/train_perception.py perception=keygrid perception_sizes@perception=<size> dataset=...
defaults:
  - /schema/perception/keygrid@_here_
  - /perception_sizes@_here_: paper
  - optional /perception_sizes/keygrid@_here_: ${perception_sizes@perception}
  - _self_
weights: ${dom_model_weights:${perception.model},${task.name},null}  # the model's file of the task; null = untrained
