# The paper's sizes (Key-Grid's PointNet++ MSG 1024/256/64/16 centroids and its decoder): each network's own
# defaults, so nothing is set. The size a learned perception config starts at; choose another with
#   perception_sizes@perception=compact|fast
# (this folder: <size>.yaml the encoder, shared by the families; <family>/<size>.yaml that family's decoder).
