# Task C: bend the L-shaped sponge into a V, then an S.
name: letter_shape
env_id: DOM-LetterShape-v1
env_kwargs:
  obs_mode: pointcloud
  sim_backend: physx_cpu
  render_backend: sapien_cpu  # "sapien_cuda" on a GPU host
  fem_device: cpu  # Warp device of the sponge: "cpu" or "cuda:0"
duration_s: 120.0  # longest trial, s
ppc_bounds: task_c  # the Table I column of the paper for this task
