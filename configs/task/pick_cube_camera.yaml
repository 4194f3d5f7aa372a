# A stock ManiSkill env with a camera: proves the renderer until dom's sponge tasks exist.
name: pick_cube_camera
env_id: PickCube-v1
env_kwargs:
  obs_mode: rgbd
  sim_backend: physx_cpu
  render_backend: sapien_cpu  # "sapien_cuda" on a GPU host
  control_mode: pd_joint_delta_pos
