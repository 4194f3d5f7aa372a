"""Whether perceived features respond to the arms along the way as the material does: the diagnosis of a closed
loop that reaches the target by its features but not by the material.

A path from the start toward the target (:class:`ScriptedPath`: the joints straight to the target configuration;
:class:`LoggedPath`: a closed-loop trial's own commands, replayed) is recorded once, with the camera clouds and
material points of every step; at ``W`` waypoints along it each joint is moved by ``+-delta`` (central
differences, ``probe_steps`` control periods at the speed limit each way). Any number of perceptions then read
the same frames (:func:`consistency`), so they are compared on identical sponge shapes. Per perception and
waypoint:

* ``J_p`` the local feature Jacobian ``(3n, 12)`` m/rad from the probes (each probe reading the mean of
  ``probe_resamples`` farthest-point subsets, to take the sampling jitter out), ``J_m`` the material ROI points'
  exact one (the FEM's, ``SpongeTaskEnv.feature_jacobian``, recorded at the waypoint; a recording made before
  it has the probes' central differences of the material instead), and ``J_hat`` the controller's estimate after
  the calibration the trial runs (its RBF network at the waypoint's ``[q; p]``; the adaptive law changes it
  online, which this does not follow);
* ``vs_material``/``vs_controller``: ``||J_p - J||_F / ||J||_F`` for ``J = J_m`` / ``J_hat``, and the share of
  feature coordinates whose row of ``J_p`` points the same way as the other's (cosine > 0);
* ``gain``: ``||J_p||_F / ||J_m||_F`` (features that move less than the material have a gain below 1);
* ``material_fd``: the probes' central differences of the material against ``J_m``, ``||J_fd - J_m||_F /
  ||J_m||_F``: what the probing itself costs (the arms' motion over ``+-delta``, the sponge's non-linearity),
  the floor under ``vs_material`` (the oracle's ``vs_material`` is it);
* ``noise``: the part of ``vs_material`` that the probe readings' own noise explains, ``||J_a - J_b||_F /
  (2 ||J_m||_F)`` for ``J_a``, ``J_b`` from the two halves of the subsets (their mean is ``J_p``): a
  ``vs_material`` well above it is systematic;
* ``explained``: the share of the features' motion from this waypoint to the next that ``J_p`` predicts from the
  joints' motion (1: linear along the path; the oracle's is the plant's own non-linearity);
* ``slide_mm``: how far each ROI keypoint has moved relative to the FEM node nearest to it at the start, beside
  ``material_mm``, how far the ROI material points have moved from the start (means over the ROI);

and along the whole path, ``step_jitter_mm`` (the RMS second difference of the loop's single readings over
sqrt(6): the standard deviation of i.i.d. noise that would give the same roughness) and, at the end of a
scripted path (held still for ``end_readings`` steps), the mean reading's distance to the target features per
ROI keypoint (``target_mm``) — the loop's own target, read as the trial reads it.

    recording = record_path(env, ScriptedPath(), seed=7)
    reports = {name: consistency(recording, reader, controller) for name, (reader, controller) in ...}

A recording is kept on disk with :func:`save_recording` / :func:`load_recording`: an ``.npz`` of its arrays with
the structure and an identity (JSON) inside (:mod:`dom_experiments.storage.array_tree`; no pickle).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from control_plugins.common.calibration import CalibrationData, collect_calibration
from control_plugins.common.estimator_controller import EstimatorController
from dom_experiments.loop.failures import FemFailure, fem_failure
from dom_experiments.loop.features import FeatureReader
from dom_experiments.storage.array_tree import load_tree, save_tree
from dom_tasks.agents import flat_qpos
from dom_tasks.common.checks import require_integer
from dom_tasks.common.joints import NUM_JOINTS
from dom_tasks.tasks.scripted import joint_line_action


@dataclass(frozen=True)
class Frame:
    """What one step leaves: ``q (12,)`` rad, the camera's sponge ``cloud (M, 3)`` m and the ``pixels (M,)`` that
    saw it (the env's ``sponge_pixels``, for fixed-pixel inputs), the task's
    ``material_points (P_m, 3)`` m (the oracle's keypoints), the ROI material points ``roi (3n,)`` m and all FEM
    ``nodes (P, 3)`` m; ``stage`` the task stage it was taken in."""

    q: np.ndarray
    cloud: np.ndarray
    pixels: np.ndarray
    material_points: np.ndarray
    roi: np.ndarray
    nodes: np.ndarray
    stage: int


@dataclass(frozen=True)
class Waypoint:
    """The probes at path step ``index``: ``plus[j]`` / ``minus[j]`` after joint ``j`` moved up / down; ``exact``
    the material ROI's exact Jacobian ``(3n, 12)`` m/rad at the step (None: a recording made before it)."""

    index: int
    plus: list[Frame]
    minus: list[Frame]
    exact: np.ndarray | None = None


@dataclass
class PathRecording:
    """A recorded path (see the module docstring). ``calibration_frames[i]`` is the frame whose index the
    placeholder features of ``calibration`` name; ``end`` the frames held still at the end (scripted paths)."""

    task: str
    seed: int
    kind: str
    reset_info: Mapping[str, Any]
    start: Frame
    path: list[Frame]
    waypoints: list[Waypoint]
    end: list[Frame]
    calibration: CalibrationData
    calibration_frames: list[Frame]


@dataclass(frozen=True)
class StoredRecording:
    """A recording read back by :func:`load_recording` with the ``identity`` (plain JSON) it was saved with."""

    identity: dict[str, Any]
    recording: PathRecording


def save_recording(path: str | Path, recording: PathRecording, identity: Mapping[str, Any]) -> None:
    """Write ``recording`` and its ``identity`` (plain JSON: what it was recorded with) to ``path`` (``.npz``)."""
    save_tree(path, {"identity": dict(identity), "recording": recording})


def load_recording(path: str | Path) -> StoredRecording:
    """The recording saved at ``path`` by :func:`save_recording`; ``FileNotFoundError`` / ``ValueError`` naming the
    file if it is missing or not one (``allow_pickle=False``: nothing in it runs)."""
    tree = load_tree(path, dataclasses=(PathRecording, Frame, Waypoint, CalibrationData))
    if not (isinstance(tree, dict) and isinstance(tree.get("recording"), PathRecording)
            and isinstance(tree.get("identity"), dict)):
        raise ValueError(f"{path}: not a path recording (saved by "
                         "dom_experiments.analysis.path_consistency.save_recording)")
    return StoredRecording(tree["identity"], tree["recording"])


class ScriptedPath:
    """The joints straight toward each stage's target configuration (:func:`joint_line_action`), a stage ending
    when no joint is more than ``tolerance`` rad from its target or after ``max_steps`` steps."""

    kind = "scripted"

    def __init__(self, tolerance: float = 1e-3, max_steps: int = 600):
        self.tolerance, self.max_steps = tolerance, max_steps

    def commands(self, task) -> Iterator[np.ndarray]:
        """Joint velocities (12,) rad/s, one per step; the caller steps the env with each before the next."""
        for stage in range(len(task.targets)):
            for _ in range(self.max_steps):
                if np.abs(task.targets[stage]["qpos"] - flat_qpos(task.agent)[0].cpu().numpy()).max() < self.tolerance:
                    break
                yield joint_line_action(task)
            if stage < len(task.targets) - 1:
                task.advance_stage()


class LoggedPath:
    """A trial's commands ``q_dot (T, 12)`` rad/s and stages ``(T,)`` from its ``log.npz``, replayed; the
    replayed joints must follow the logged ``q (T, 12)`` to ``tolerance`` rad (else it is not this task, seed
    and config)."""

    kind = "logged"

    def __init__(self, log: Mapping[str, np.ndarray], tolerance: float = 1e-4):
        self.q_dot, self.stage, self.q = (np.asarray(log[k]) for k in ("q_dot", "stage", "q"))
        self.tolerance = tolerance

    def commands(self, task) -> Iterator[np.ndarray]:
        """As :meth:`ScriptedPath.commands`."""
        for step, q_dot in enumerate(self.q_dot):
            while task.stage < self.stage[step]:
                task.advance_stage()
            error = np.abs(flat_qpos(task.agent)[0].cpu().numpy() - self.q[step]).max()
            if error > self.tolerance:
                raise ValueError(f"the replay left the logged path at step {step} (joint error {error:.2e} rad): "
                                 "not this task, seed or config")
            yield q_dot


def record_path(env, path: ScriptedPath | LoggedPath, seed: int, waypoints: int = 5, probe_steps: int = 3,
                end_readings: int = 12, calibration_samples: int = 100, calibration_hold_steps: int = 5,
                progress: bool = True) -> PathRecording:
    """Record ``path`` on ``env`` (a sponge task with ``obs_mode="pointcloud"`` and ``stage_switch="perceived"``)
    from the start of ``seed``: the trial's calibration motions, then (after a fresh reset, as a trial does) the
    path, then the path again with the probes at its waypoints (so the path's own frames are undisturbed)."""
    task = env.unwrapped
    if task.task_options.stage_switch != "perceived":
        raise ValueError("record_path drives the stages itself: make the env with stage_switch='perceived'")
    for name, value, minimum in (("waypoints", waypoints, 2), ("probe_steps", probe_steps, 1),
                                 ("end_readings", end_readings, 0)):
        require_integer(name, value, minimum)
    bar = tqdm(desc=f"recording a {path.kind} path", unit="step", disable=not progress)

    def step(q_dot: np.ndarray) -> Frame:
        obs, _, _, _, info = env.step(q_dot)
        failure = fem_failure(info)
        if failure is not None:
            raise FemFailure(f"FEM failure while recording the path: {failure}")
        bar.update(1)
        return frame_of(task, obs, info)

    env.reset(seed=seed)
    calibration_frames = [step(np.zeros(NUM_JOINTS))]

    def calibration_step(q_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        calibration_frames.append(step(q_dot))  # the placeholder feature: the frame's index
        return calibration_frames[-1].q, np.array([len(calibration_frames) - 1, 0.0, 0.0])

    calibration = collect_calibration(
        calibration_step, calibration_frames[0].q, np.zeros(3), dt=task.control_timestep,
        num_samples=calibration_samples, speed=task.task_options.joint_speed_clip,
        hold_steps=calibration_hold_steps, seed=seed)

    obs, reset_info = env.reset(seed=seed)
    start = frame_of(task, obs, reset_info)
    frames, commands, stages = [start], [], []
    for q_dot in path.commands(task):
        stages.append(task.stage)
        commands.append(q_dot)
        frames.append(step(q_dot))
    end = [step(np.zeros(NUM_JOINTS)) for _ in range(end_readings if path.kind == "scripted" else 0)]

    indices = set(np.linspace(0, len(frames) - 1, waypoints).round().astype(int).tolist())
    env.reset(seed=seed)
    probes = []
    for i in range(len(frames)):
        exact = task.feature_jacobian() if i in indices else None  # before the probes move the arms
        if i in indices:
            waypoint = probe_joints(frames[i], i, probe_steps, task.task_options.joint_speed_clip, step)
            probes.append(replace(waypoint, exact=exact))
        if i < len(commands):
            while task.stage < stages[i]:
                task.advance_stage()
            step(commands[i])
    bar.close()
    name = env.spec.id if env.spec else type(task).__name__
    return PathRecording(task=name, seed=seed, kind=path.kind, reset_info=reset_info, start=start,
                         path=frames, waypoints=probes, end=end, calibration=calibration,
                         calibration_frames=calibration_frames)


def probe_joints(frame: Frame, index: int, probe_steps: int, speed: float, step) -> Waypoint:
    """Each joint up ``probe_steps`` periods at ``speed``, down twice as long, up again: back where it was."""
    plus, minus = [], []
    for joint in range(NUM_JOINTS):
        q_dot = np.zeros(NUM_JOINTS)
        q_dot[joint] = speed
        for sign, frames, count in ((1, plus, probe_steps), (-1, minus, 2 * probe_steps), (1, None, probe_steps)):
            for _ in range(count):
                last = step(sign * q_dot)
            if frames is not None:
                frames.append(last)
    return Waypoint(index=index, plus=plus, minus=minus)


def central_jacobian(waypoint: Waypoint, value) -> np.ndarray:
    """``(..., 3n, 12)``: column ``j`` the difference of ``value (..., 3n)`` between joint ``j``'s up and down
    probes over the joint's measured motion."""
    columns = [(value(up) - value(down)) / (up.q[j] - down.q[j])
               for j, (up, down) in enumerate(zip(waypoint.plus, waypoint.minus, strict=True))]
    return np.stack(columns, axis=-1)


def _relative(jac: np.ndarray, reference: np.ndarray) -> float:
    return float(np.linalg.norm(jac - reference) / np.linalg.norm(reference))


def _rows_agree(jac: np.ndarray, reference: np.ndarray) -> float:
    """Share of rows (feature coordinates) of ``jac`` with a positive cosine to the same row of ``reference``."""
    dot = np.sum(jac * reference, axis=1)
    return float(np.mean(dot > 0))


@dataclass(frozen=True)
class WaypointReport:
    """One waypoint's measures (see the module docstring); ``rows_*`` are shares of the ``3n`` coordinates."""

    index: int
    t: float
    vs_material: float
    rows_material: float
    vs_controller: float
    rows_controller: float
    gain: float
    noise: float
    material_fd: float
    explained: float
    slide_mm: float
    material_mm: float


@dataclass(frozen=True)
class ConsistencyReport:
    """One perception's measures along a recorded path (see the module docstring)."""

    waypoints: list[WaypointReport]
    step_jitter_mm: float
    target_mm: list[float] = field(default_factory=list)

    def summary(self) -> dict[str, float]:
        """Means over the waypoints (``explained`` over the segments between them), the largest slide, the
        path's step jitter and the mean target distance."""
        rows = self.waypoints
        out = {key: float(np.mean([getattr(r, key) for r in rows]))
               for key in ("vs_material", "rows_material", "vs_controller", "rows_controller", "gain", "noise",
                           "material_fd")}
        out["explained"] = float(np.mean([r.explained for r in rows[:-1]]))
        out["slide_mm"] = float(max(r.slide_mm for r in rows))
        out["material_mm"] = float(max(r.material_mm for r in rows))
        out["step_jitter_mm"] = self.step_jitter_mm
        out["target_mm"] = float(np.mean(self.target_mm)) if self.target_mm else float("nan")
        return out


def consistency(recording: PathRecording, reader: FeatureReader, controller: EstimatorController,
                probe_resamples: int = 8, dt: float = 0.1, progress: bool = True) -> ConsistencyReport:
    """Measure ``reader``'s features along ``recording`` (module docstring); ``controller`` is calibrated here on
    the recording's calibration motions as read by ``reader`` (single readings, as in a trial)."""
    start = recording.start
    reader.select_roi_of(start.cloud, start.material_points, start.roi, start.pixels)
    work = len(recording.calibration_frames) + len(recording.path) + len(recording.end) \
        + len(recording.waypoints) * (1 + 2 * NUM_JOINTS)
    bar = tqdm(total=work, desc=f"reading with {type(reader.extractor).__name__}", unit="frame",
               disable=not progress)

    def read(frame: Frame) -> np.ndarray:
        """The loop's single reading of ``frame``'s features ``(3n,)`` m."""
        bar.update(1)
        return reader.roi_features(reader.reading(frame.cloud, frame.material_points, frame.pixels))

    def read_halves(frame: Frame) -> np.ndarray:
        """``(2, 3n)`` m: the mean features over each half of ``probe_resamples`` subsets (material readers: two
        readings)."""
        bar.update(1)
        if reader.extractor.input_key == "material_points":
            samples = np.stack([reader.reading(None, frame.material_points) for _ in range(2)])
        else:
            samples = reader.subset_keypoints(frame.cloud, max(2 * (probe_resamples // 2), 2), frame.pixels)
        halves = np.stack([half.mean(axis=0) for half in np.array_split(samples, 2)])
        return np.stack([reader.roi_features(h) for h in halves])

    calibration_p = np.array([read(frame) for frame in recording.calibration_frames])
    index = recording.calibration.p[:, 0].astype(int)
    after = (recording.calibration.p[:, 0] + recording.calibration.dp[:, 0]).round().astype(int)
    controller.calibrate(CalibrationData(q=recording.calibration.q, p=calibration_p[index], dq=recording.calibration.dq,
                                         dp=calibration_p[after] - calibration_p[index]))
    single = np.array([read(frame) for frame in recording.path])
    end = np.array([read(frame) for frame in recording.end])

    # the ROI keypoints' anchors: the FEM node nearest to each at the start, and the offset from it
    start_points = read_halves(start).mean(axis=0).reshape(-1, 3)
    anchors = np.linalg.norm(start.nodes[None] - start_points[:, None], axis=-1).argmin(axis=1)
    offsets = start_points - start.nodes[anchors]

    measured = []
    for waypoint in recording.waypoints:
        frame = recording.path[waypoint.index]
        mean_reading = read_halves(frame).mean(axis=0)
        jac_halves = central_jacobian(waypoint, read_halves)  # (2, 3n, 12)
        jac_fd = central_jacobian(waypoint, lambda f: f.roi)
        jac_p, jac_m = jac_halves.mean(axis=0), jac_fd if waypoint.exact is None else waypoint.exact
        estimator = controller.estimator
        jac_hat = estimator.jacobian(estimator.features(np.concatenate([frame.q, single[waypoint.index]])))
        slide = np.linalg.norm(mean_reading.reshape(-1, 3) - (frame.nodes[anchors] + offsets), axis=1)
        material = np.linalg.norm((frame.roi - start.roi).reshape(-1, 3), axis=1)
        noise = float(np.linalg.norm(jac_halves[0] - jac_halves[1]) / (2 * np.linalg.norm(jac_m)))
        measured.append((waypoint.index, frame, mean_reading, jac_p, jac_m, jac_hat, slide, material, noise,
                         _relative(jac_fd, jac_m)))
    bar.close()

    reports = []
    for k, (i, frame, reading, jac_p, jac_m, jac_hat, slide, material, noise, material_fd) in enumerate(measured):
        explained = float("nan")
        if k + 1 < len(measured):
            _, next_frame, next_reading, *_ = measured[k + 1]
            moved = next_reading - reading
            predicted = jac_p @ (next_frame.q - frame.q)
            explained = 1.0 - float(np.sum((moved - predicted) ** 2) / max(np.sum(moved**2), 1e-18))
        reports.append(WaypointReport(
            index=int(i), t=i * dt, vs_material=_relative(jac_p, jac_m), rows_material=_rows_agree(jac_p, jac_m),
            vs_controller=_relative(jac_p, jac_hat), rows_controller=_rows_agree(jac_p, jac_hat),
            gain=float(np.linalg.norm(jac_p) / np.linalg.norm(jac_m)), noise=noise, material_fd=material_fd,
            explained=explained,
            slide_mm=1e3 * float(slide.mean()), material_mm=1e3 * float(material.mean())))
    second = np.diff(single, n=2, axis=0)
    jitter = 1e3 * float(np.sqrt(np.mean(second**2)) / np.sqrt(6.0)) if len(second) else float("nan")
    target_mm = []
    if len(end):
        target = reader.target_features(recording.reset_info, recording.end[-1].stage)
        target_mm = (1e3 * np.linalg.norm((end.mean(axis=0) - target).reshape(-1, 3), axis=1)).tolist()
    return ConsistencyReport(waypoints=reports, step_jitter_mm=jitter, target_mm=target_mm)


def frame_of(task, obs, info) -> Frame:
    """The :class:`Frame` of one step of ``task`` (its observation ``obs`` and ``info``)."""
    return Frame(q=info["q"][0].numpy().astype(np.float64), cloud=task.sponge_cloud(obs),
                 pixels=task.sponge_pixels(obs),
                 material_points=info["material_points"][0].numpy(), roi=info["features"][0].numpy().astype(np.float64),
                 nodes=task.sponge_sim.positions[0].astype(np.float64), stage=int(info["stage"][0]))
