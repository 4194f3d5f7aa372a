# @package task.env_kwargs.depth_noise
# A D435-class camera's depth noise on the top camera (the task option depth_noise: axial noise growing with depth
# squared, flying pixels and holes at depth edges, quantisation to the depth unit), seeded by each episode's seed.
# Every key, its default and its source: dom_tasks/scene/depth_noise.py (DepthNoiseOptions). The level:
#   python tools/run.py depth_noise=d435 task.env_kwargs.depth_noise.scale=0.5
scale: 1.0  # multiplies the axial noise's sigma, the flying-pixel probability and the hole fractions; 0: quantisation only
