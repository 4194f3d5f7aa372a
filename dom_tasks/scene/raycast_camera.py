"""A depth camera ray-cast with Warp against N envs' deformed sponges: the top camera's sponge cloud, batched.

:class:`RaycastCamera` keeps one ``wp.Mesh`` per env over the FEM's surface triangles (the render mesh's:
``TetMesh.surface_faces_local`` over ``positions[:, surface_node_ids]``), refits them to the node positions of
each :meth:`~RaycastCamera.cast`, and casts one ray per pixel of a pinhole camera (:class:`PinholeCamera`, made
from the ManiSkill top camera's config by :meth:`PinholeCamera.from_config`) in one kernel launch over
(env, pixel), on ``"cpu"`` or ``"cuda:N"`` alike. The result (:class:`RaycastFrame`) holds per env the depth
image, the world points and which pixels see the sponge, and the depth of whatever each pixel sees first (the
sponge, an occluder or the table plane); :meth:`RaycastFrame.cloud` is what
:func:`~dom_tasks.scene.camera.capture_object_cloud` returns for the sponge (world points (M, 3) m, in the
image's row-major pixel order, so the cloud preparation keeps the same points). :meth:`RaycastCamera.add_noise`
gives the frame a D435-class camera would (:mod:`dom_tasks.scene.depth_noise`, on that whole depth image, so the
sponge's edge pixels fly towards the table or the arms as they do in the rendered camera's image).

What hides the sponge: the sponge itself (the first surface hit), the near and far clip planes (on depth, as
the rasteriser clips), and the :class:`~dom_tasks.scene.occluders.Occluders` passed to ``cast``, boxes and
cylinders: the arms' clamps and wrists (:func:`~dom_tasks.scene.occluders.arm_occluders`, from the TCP poses and
the wrist angles) and Task B's block (:func:`~dom_tasks.scene.occluders.static_box_occluders`).

Measured against the rendered camera (``tests/test_raycast_camera.py``, scripted episodes of the three tasks, 5
states each): without occluders 14-28 % of the ray-cast sponge pixels are ones the arms hide (Chamfer 0.55-1.76
mm); the clamp and ``wrist_3_link`` alone leave up to 50 pixels that ``wrist_2_link`` hides; with all three, 0-1
pixel the ray cast sees and the renderer does not, and 3-57 the other way: cylinders are drawn as polygons, a
few pixels smaller than the exact ones here, and silhouette ties (a row of 46 pixels in Task A where the
sponge's back edge lies on a row of pixel centres); IoU >= 0.998, Chamfer <= 0.17 mm. Not modelled: the links
above ``wrist_2_link`` (they hid no sponge pixel in those episodes), the table and the marker (below the sponge).
Task B's block is modelled but hid no sponge pixel either (it stands inside the hole, below its rim).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from contextlib import nullcontext
from dataclasses import dataclass

import numpy as np
import torch
import warp as wp
from scipy.spatial.transform import Rotation

from dom_tasks.common.checks import require, require_integer
from dom_tasks.scene.depth_noise import DepthNoiseOptions, add_depth_noise
from dom_tasks.scene.occluders import Occluders, ray_shape_entry
from dom_tasks.softbody.mesh import TetMesh


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera: OpenCV intrinsics and pose (x right, y down, z forward along the optical axis).

    Attributes:
        width, height: image size, px.
        intrinsic: ``(3, 3)`` float64, px: ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``; pixel (u, v) spans
            [u, u + 1) x [v, v + 1), its centre at (u + 0.5, v + 0.5).
        cam2world: ``(4, 4)`` float64 world pose of the OpenCV camera frame, m.
        near, far: clip distances along the optical axis (depth), m.
    """

    width: int
    height: int
    intrinsic: np.ndarray
    cam2world: np.ndarray
    near: float
    far: float

    def __post_init__(self):
        for name in ("width", "height"):
            require_integer(name, getattr(self, name), 1)
        intrinsic, cam2world = np.asarray(self.intrinsic, float), np.asarray(self.cam2world, float)
        if intrinsic.shape != (3, 3) or cam2world.shape != (4, 4):
            raise ValueError(f"need intrinsic (3, 3) and cam2world (4, 4); got {intrinsic.shape}, {cam2world.shape}")
        if not 0 < self.near < self.far or not (np.isfinite(intrinsic).all() and np.isfinite(cam2world).all()):
            raise ValueError(f"need 0 < near < far and finite matrices; got near={self.near}, far={self.far}")
        object.__setattr__(self, "intrinsic", intrinsic)
        object.__setattr__(self, "cam2world", cam2world)

    @classmethod
    def from_config(cls, config) -> PinholeCamera:
        """The camera of a ManiSkill ``CameraConfig`` (e.g. :func:`~dom_tasks.scene.camera.top_camera_config`):
        its ``width``, ``height``, ``near``, ``far``, its ``intrinsic`` or else its vertical ``fov`` (rad; square
        pixels, principal point at the image centre, as SAPIEN sets them), and its ``pose`` (SAPIEN's camera
        frame: x forward, y left, z up; a ``sapien.Pose`` or a ManiSkill ``Pose`` of one env)."""
        if config.intrinsic is not None:
            intrinsic = np.asarray(config.intrinsic, dtype=np.float64)
        else:
            focal = config.height / 2 / np.tan(config.fov / 2)
            intrinsic = np.array([[focal, 0.0, config.width / 2], [0.0, focal, config.height / 2], [0.0, 0.0, 1.0]])
        pose = config.pose
        raw = pose.raw_pose.reshape(-1).cpu().numpy() if hasattr(pose, "raw_pose") else np.r_[pose.p, pose.q]
        if raw.shape != (7,):
            raise ValueError(f"the camera config's pose must be one pose (7,), got {raw.shape}")
        forward, left, up = Rotation.from_quat(raw[[4, 5, 6, 3]]).as_matrix().T
        cam2world = np.eye(4)
        cam2world[:3, :3] = np.stack([-left, -up, forward], axis=1)  # OpenCV axes: right, down, forward
        cam2world[:3, 3] = raw[:3]
        return cls(int(config.width), int(config.height), intrinsic, cam2world, float(config.near),
                   float(config.far))



@dataclass(frozen=True)
class RaycastOptions:
    """How :class:`RaycastCamera` turns hits into points.

    Attributes:
        whole_millimetres: the ManiSkill top camera (shader pack ``minimal``) stores each pixel's OpenGL
            camera-frame position as int16 millimetres, truncated toward zero, and ManiSkill's point cloud divides
            them by 1000 and maps them to the world with ``cam2world_gl`` in float32; with True (the default)
            the ray-cast points go the same way, so where a pixel's rendered and ray-cast positions round to the
            same millimetres their world points are the same floats. That matters downstream: the cloud
            preparation's 1.5 mm voxels cut the 1 mm grid, so a last-bit difference moves a point to another
            voxel and changes the farthest-point subset (measured on Task C at reset, the mean Key-Grid reading
            over 8 subsets against the rendered cloud's: exact positions 3.2 mm, whole millimetres mapped
            otherwise 1.6 mm, mapped as ManiSkill does 1.2 mm, the rendered cloud's own second set of 8 subsets
            0.4 mm). False keeps the positions exact.
        table_z: m, world height of the table plane that :attr:`RaycastFrame.scene_depth` sees where no sponge or
            occluder is (dom's table top: z = 0).
    """

    whole_millimetres: bool = True
    table_z: float = 0.0


@dataclass(frozen=True)
class RaycastFrame:
    """One cast of ``E`` envs (torch tensors on the camera's device); pixels in row-major order from the top left.

    Attributes:
        depth: ``(E, H, W)`` float32, m along the optical axis to the sponge; 0 where the pixel does not see it.
        points: ``(E, H * W, 3)`` float32 world points, m (computed as ManiSkill's point cloud computes them);
            0 where ``hit`` is False.
        hit: ``(E, H * W)`` bool, whether the pixel sees the sponge (its segmentation).
        scene_depth: ``(E, H, W)`` float32, m along the optical axis to the first surface of any kind (the sponge,
            an occluder, the table plane; in whole millimetres as ``depth`` is with ``whole_millimetres``); 0
            where none is between the clip planes. Equal to ``depth`` where ``hit``.
    """

    depth: torch.Tensor
    points: torch.Tensor
    hit: torch.Tensor
    scene_depth: torch.Tensor

    def cloud(self, env: int) -> np.ndarray:
        """Env ``env``'s sponge points ``(M, 3)`` float32, world m, in pixel order (as ``capture_object_cloud``)."""
        return self.points[env][self.hit[env]].cpu().numpy()

    def clouds(self) -> list[np.ndarray]:
        """:meth:`cloud` of every env."""
        return [self.cloud(env) for env in range(len(self.hit))]


class RaycastCamera:
    """Ray-casts ``camera`` against ``num_envs`` copies of ``mesh``'s surface on a Warp ``device``.

    Args:
        mesh: the sponge's tet mesh (its surface triangles, outward); node ``i`` of a cast's positions is its
            node ``i``.
        camera: the pinhole camera, shared by all envs.
        num_envs: how many sponges each cast covers.
        device: Warp device, ``"cpu"`` or ``"cuda:N"``.
        options: how hits become points (default: in whole millimetres, as the ManiSkill camera's).
    """

    def __init__(self, mesh: TetMesh, camera: PinholeCamera, num_envs: int = 1, device: str = "cpu",
                 options: RaycastOptions | None = None):
        require_integer("num_envs", num_envs, 1)
        wp.init()
        self.mesh, self.camera, self.num_envs, self.device = mesh, camera, num_envs, str(wp.get_device(device))
        self.options = options or RaycastOptions()
        self._torch_device = wp.device_to_torch(self.device)
        self._surface_ids = torch.as_tensor(mesh.surface_node_ids, dtype=torch.int64, device=self._torch_device)
        faces = wp.array(mesh.surface_faces_local().reshape(-1), dtype=wp.int32, device=self.device)
        surface = mesh.vertices[mesh.surface_node_ids]
        self._points = wp.array(np.tile(surface, (num_envs, 1, 1)), dtype=wp.vec3, device=self.device)
        self._meshes = [wp.Mesh(points=self._points[env], indices=faces) for env in range(num_envs)]
        self._mesh_ids = wp.array([m.id for m in self._meshes], dtype=wp.uint64, device=self.device)
        cam2world_gl = camera.cam2world @ np.diag([1.0, -1.0, -1.0, 1.0])  # OpenGL axes: right, up, backward
        self._cam2world_gl = torch.as_tensor(cam2world_gl, dtype=torch.float32, device=self._torch_device)[None]
        self._no_occluders = Occluders(np.zeros(0), np.zeros((0, 3)), np.zeros((num_envs, 0, 7)))

    def cast(self, positions, occluders: Occluders | None = None) -> RaycastFrame:
        """The camera's view of the sponges at node ``positions`` ``(E, N, 3)`` m (numpy, torch or a Warp
        ``(E, N)`` vec3 array such as ``SoftBodySim.positions_warp``), hidden where ``occluders`` (of the same
        ``E`` envs) are nearer."""
        self.refit(positions)
        return self.render(occluders)

    def refit(self, positions) -> None:
        """Move the envs' surface meshes to node ``positions`` ``(E, N, 3)`` m and refit their BVHs."""
        positions = _as_torch(positions, self._torch_device)
        expected = (self.num_envs, self.mesh.num_nodes, 3)
        if tuple(positions.shape) != expected:
            raise ValueError(f"positions must be (num_envs, num_nodes, 3) = {expected}, got {tuple(positions.shape)}")
        if not torch.isfinite(positions).all():
            raise ValueError("positions contain NaN or inf")
        with self._torch_stream():
            wp.to_torch(self._points).copy_(positions[:, self._surface_ids])
            for mesh in self._meshes:
                mesh.refit()

    def render(self, occluders: Occluders | None = None) -> RaycastFrame:
        """Cast the rays against the meshes as last refitted (see :meth:`cast`)."""
        occluders = self._no_occluders if occluders is None else occluders
        if occluders.num_envs != self.num_envs:
            raise ValueError(f"occluders cover {occluders.num_envs} envs, the camera {self.num_envs}")
        camera, pixels = self.camera, self.camera.width * self.camera.height
        kinds, sizes, world_to_shape, spheres = occluders.warp_arrays(self.device)
        millimetres = wp.zeros((self.num_envs, pixels), dtype=wp.vec3, device=self.device)
        hit = wp.zeros((self.num_envs, pixels), dtype=wp.bool, device=self.device)
        scene_millimetres = wp.zeros((self.num_envs, pixels), dtype=wp.float32, device=self.device)
        fx, fy, cx, cy = camera.intrinsic[0, 0], camera.intrinsic[1, 1], camera.intrinsic[0, 2], camera.intrinsic[1, 2]
        with self._torch_stream():
            wp.launch(_cast_kernel, dim=(self.num_envs, pixels), device=self.device,
                      inputs=[self._mesh_ids, camera.width, wp.vec4(fx, fy, cx, cy),
                              wp.mat33(camera.cam2world[:3, :3]), wp.vec3(camera.cam2world[:3, 3]), camera.near,
                              camera.far, self.options.whole_millimetres, self.options.table_z,
                              occluders.num_shapes, kinds, sizes, world_to_shape, spheres],
                      outputs=[millimetres, hit, scene_millimetres])
        # as ManiSkill's point cloud: OpenGL camera-frame metres, w = 1 on the object, to the world by cam2world_gl
        in_camera = wp.to_torch(millimetres) / 1000.0
        hit = wp.to_torch(hit)
        homogeneous = torch.cat([in_camera, hit[..., None].to(torch.float32)], dim=-1)
        points = (homogeneous @ self._cam2world_gl.transpose(1, 2))[..., :3]
        depth = -in_camera[..., 2].view(self.num_envs, camera.height, camera.width)
        scene_depth = (wp.to_torch(scene_millimetres) / 1000.0).view(self.num_envs, camera.height, camera.width)
        return RaycastFrame(depth, points, hit, scene_depth)

    def add_noise(self, frame: RaycastFrame, options: DepthNoiseOptions,
                  rngs: Sequence[np.random.Generator]) -> RaycastFrame:
        """``frame`` (of this camera) as a D435-class camera would see it: each env's :attr:`RaycastFrame.scene_depth`
        through :func:`~dom_tasks.scene.depth_noise.add_depth_noise` with ``options`` and its generator of
        ``rngs`` (one per env), the sponge's points moved along their rays to the noisy depth; pixels that lost
        their depth see no sponge. On the camera's device, as ``frame``."""
        require("rngs", len(rngs), len(rngs) == self.num_envs, f"one generator per env ({self.num_envs})")
        origin = self.camera.cam2world[:3, 3]
        scene = frame.scene_depth.cpu().numpy()
        shape = (self.camera.height, self.camera.width)
        noisy_scene, noisy_points = np.zeros_like(scene), np.zeros(frame.points.shape, np.float32)
        for env, rng in enumerate(rngs):
            noisy = add_depth_noise(scene[env], self.camera.intrinsic[0, 0], options, rng)
            from_camera = frame.points[env].cpu().numpy().astype(np.float64).reshape(*shape, 3) - origin
            moved = noisy.moved(from_camera, scene[env]).reshape(-1, 3) + origin
            noisy_scene[env] = noisy.depth
            noisy_points[env] = np.where(frame.hit[env].cpu().numpy()[:, None], moved, 0.0)
        device = frame.hit.device
        scene_depth = torch.from_numpy(noisy_scene).to(device)
        hit = frame.hit & (scene_depth.view(self.num_envs, -1) > 0)
        return RaycastFrame(torch.where(hit.view_as(scene_depth), scene_depth, 0.0),
                            torch.from_numpy(noisy_points).to(device) * hit[..., None], hit, scene_depth)

    def _torch_stream(self):
        """On CUDA, Warp's work on torch's current stream (so the torch steps around it are ordered with it)."""
        if not wp.get_device(self.device).is_cuda:
            return nullcontext()
        return wp.ScopedStream(wp.stream_from_torch(torch.cuda.current_stream(self._torch_device)))


@dataclass(frozen=True)
class RaycastTiming:
    """Median wall times of :meth:`RaycastCamera.cast` over repeats, ms.

    Attributes:
        num_envs: envs per cast.
        refit_ms: moving the meshes and refitting their BVHs, per cast.
        render_ms: the ray-cast kernel and its result, per cast.
        clouds_ms: :meth:`RaycastFrame.clouds` (the per-env clouds as numpy), per cast.
        per_env_step_ms: the three together divided by ``num_envs``.
    """

    num_envs: int
    refit_ms: float
    render_ms: float
    clouds_ms: float
    per_env_step_ms: float


def time_raycast(camera: RaycastCamera, positions, occluders: Occluders | None = None,
                 repeats: int = 5) -> RaycastTiming:
    """Time ``camera.cast(positions, occluders)`` (arguments as there) ``repeats`` times after one warm-up cast
    (which compiles the kernel on first use)."""
    require_integer("repeats", repeats, 1)
    camera.cast(positions, occluders).clouds()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        camera.refit(positions)
        refitted = time.perf_counter()
        frame = camera.render(occluders)
        wp.synchronize_device(camera.device)
        rendered = time.perf_counter()
        frame.clouds()
        times.append((refitted - start, rendered - refitted, time.perf_counter() - rendered))
    refit, render, clouds = (1e3 * float(t) for t in np.median(np.array(times), axis=0))
    return RaycastTiming(camera.num_envs, refit, render, clouds, (refit + render + clouds) / camera.num_envs)


def _as_torch(positions, device: str) -> torch.Tensor:
    """``positions`` (numpy, torch or a Warp (E, N) vec3 array) as a float32 ``(E, N, 3)`` tensor on ``device``."""
    if isinstance(positions, wp.array):
        tensor = wp.to_torch(positions)
        tensor = tensor.view(*positions.shape, 3) if positions.ndim == 2 else tensor
    else:
        tensor = torch.as_tensor(positions)
    return tensor.to(device=device, dtype=torch.float32)


@wp.kernel
def _cast_kernel(meshes: wp.array(dtype=wp.uint64), width: int, focal_centre: wp.vec4, rotation: wp.mat33,
                 origin: wp.vec3, near: float, far: float, whole_millimetres: bool, table_z: float, num_shapes: int,
                 kinds: wp.array(dtype=wp.int32), sizes: wp.array(dtype=wp.vec3),
                 world_to_shape: wp.array2d(dtype=wp.transform), spheres: wp.array2d(dtype=wp.vec4),
                 millimetres: wp.array2d(dtype=wp.vec3),
                 hit: wp.array2d(dtype=wp.bool), scene_millimetres: wp.array2d(dtype=float)):
    """Per (env, pixel): the first sponge surface between the clip planes, unless an occluder is nearer; the hit
    in the OpenGL camera frame, mm, truncated toward zero if ``whole_millimetres``; and the depth of the first
    surface of any kind (the sponge, an occluder, the table plane ``z = table_z``), mm, truncated alike."""
    env, pixel = wp.tid()
    u = float(pixel % width) + 0.5
    v = float(pixel // width) + 0.5
    in_camera = wp.vec3((u - focal_centre[2]) / focal_centre[0], (v - focal_centre[3]) / focal_centre[1], 1.0)
    along = rotation @ in_camera
    stretch = wp.length(along)  # metres along the ray per metre of depth
    direction = along / stretch
    t_near = near * stretch
    t_far = far * stretch
    query = wp.mesh_query_ray(meshes[env], origin + t_near * direction, direction, t_far - t_near)
    t = t_far
    if query.result:
        t = t_near + query.t
    seen = t  # the first surface of any kind
    for shape in range(num_shapes):
        seen = wp.min(seen, ray_shape_entry(kinds[shape], sizes[shape], world_to_shape[env, shape],
                                            spheres[env, shape], origin, direction, t_near, seen))
    if direction[2] < 0.0:
        t_table = (table_z - origin[2]) / direction[2]
        if t_table >= t_near and t_table < seen:
            seen = t_table
    if seen < t_far:
        scene = seen / stretch * 1000.0
        if whole_millimetres:
            scene = wp.trunc(scene)
        scene_millimetres[env, pixel] = scene
    if not query.result or seen < t:
        return
    opencv = (t / stretch) * in_camera
    opengl = wp.vec3(opencv[0], -opencv[1], -opencv[2]) * 1000.0
    if whole_millimetres:
        opengl = wp.vec3(wp.trunc(opengl[0]), wp.trunc(opengl[1]), wp.trunc(opengl[2]))
    millimetres[env, pixel] = opengl
    hit[env, pixel] = True
