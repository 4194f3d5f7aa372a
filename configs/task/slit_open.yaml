# Task A: open the slit until the ArUco marker under it is seen.
name: slit_open
env_id: DOM-SlitOpen-v1
env_kwargs:
  obs_mode: pointcloud
  sim_backend: physx_cpu
  render_backend: sapien_cpu  # "sapien_cuda" on a GPU host
  fem_device: cpu  # Warp device of the sponge: "cpu" or "cuda:0"
duration_s: 40.0  # longest trial, s
ppc_bounds: task_a  # the Table I column of the paper for this task
