# @package _global_
# No depth noise (the default): the cameras' depth as rendered or ray-cast. configs/depth_noise/d435.yaml turns it on.
