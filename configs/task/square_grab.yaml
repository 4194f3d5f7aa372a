# Task B: open the square hole, then lower and close it around the block.
name: square_grab
env_id: DOM-SquareGrab-v1
env_kwargs:
  obs_mode: pointcloud
  sim_backend: physx_cpu
  render_backend: sapien_cpu  # "sapien_cuda" on a GPU host
  fem_device: cpu  # Warp device of the sponge: "cpu" or "cuda:0"
duration_s: 120.0  # longest trial, s
ppc_bounds: task_b  # the Table I column of the paper for this task
