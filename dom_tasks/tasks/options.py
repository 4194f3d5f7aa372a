"""The sponge tasks' own options: what ``gym.make(task_id, **options)`` takes besides ManiSkill's keywords.

:class:`SpongeTaskOptions` holds them, typed, frozen and validated once; the env keeps it as
``env.unwrapped.task_options``; :meth:`SpongeTaskOptions.from_keywords` picks them out of an env's keywords,
refusing unknown ones (both envs, the ManiSkill one and the batched one, take their options so).
:data:`STAGE_SWITCHES` is the one stage-switch vocabulary, shared by the env and the experiment layer.
"""

from __future__ import annotations

import re
from collections.abc import Collection, Mapping
from dataclasses import dataclass, fields
from typing import Any, Literal, get_args

from dom_tasks.agents import PAPER_JOINT_SPEED_CLIP, UR3
from dom_tasks.common.checks import is_finite, is_integer, is_positive, require
from dom_tasks.scene.depth_noise import DepthNoiseOptions
from dom_tasks.softbody import NeoHookeanMaterial, SolverSettings

StageSwitch = Literal["ground_truth", "perceived"]
STAGE_SWITCHES: tuple[str, ...] = get_args(StageSwitch)
"""Who ends a stage of a multi-stage task (B, C).

``"ground_truth"``: the env, once the ground-truth ROI error is below the task's ``success_threshold``.
``"perceived"``: the caller, by calling the env's ``advance_stage()`` once its *perceived* feature error is
below the threshold (the paper's protocol: a real system has no ground truth); the env never switches on its
own.
"""

FEM_DEVICE = re.compile(r"cpu|cuda(:\d+)?")
"""Warp device names the sponge's FEM accepts."""


@dataclass(frozen=True)
class SpongeTaskOptions:
    """The options of a sponge task (``gym.make`` keywords of the same names); each invalid value raises a
    ValueError naming the option, the value and what is allowed.

    Attributes:
        joint_speed_clip: rad/s, each joint's speed limit (the paper's 0.03); in (0, pi] (the UR3's slowest
            joint). Actions beyond it are clipped and counted in ``info["clipped_actions"]``.
        control_freq: Hz, a positive integer: control steps per second, one FEM solve each (PhysX runs 10
            substeps per control step).
        camera_width, camera_height: px, the top camera's resolution (positive integers).
        fem_device: Warp device of the sponge's FEM: ``"cpu"``, ``"cuda"`` or ``"cuda:N"``.
        youngs_modulus: Pa, > 0; poisson_ratio: in [0, 0.5); density: kg/m^3, >= 0: the sponge's Stable
            Neo-Hookean material (:class:`~dom_tasks.softbody.NeoHookeanMaterial`).
        target_scale: >= 0, multiplies the sampled target TCP offsets (m) and yaws (rad); 0 makes the start
            the target.
        stage_switch: one of :data:`STAGE_SWITCHES`: ``"ground_truth"`` (the env switches) or ``"perceived"``
            (only ``advance_stage()`` does).
        fem_max_substeps: a positive integer, the bound of the solver's retries: a control step's solve that
            fails is tried again with twice the sub-steps, up to this many
            (:attr:`~dom_tasks.softbody.SolverSettings.max_substeps`).
        fem_time_budget_s: s, wall time a control step's solve may take, all retries included (a positive
            finite number, or None for no budget): past it the solve fails, so a step ends within about one
            Newton step of it. The solves at reset (the start equilibrium, each stage's target) get
            :attr:`fem_reset_time_budget_s`. A solve that does not converge within its retries and budget ends
            the episode (see :class:`~dom_tasks.tasks.sponge_env.SpongeTaskEnv`).
        mesh_pitch: m, the voxel pitch of the sponge's tet mesh: 0.01 the tasks' default mesh (Task A's sponge
            1,395 nodes), 0.02 a coarse one (240 nodes, a quarter of the default's solve time or less:
            ``tools/bench_softbody.py``). The material points, ROI and targets are the default mesh's, embedded
            (:class:`~dom_tasks.tasks.material_points.MaterialPoints`), so errors mean the same material at
            every pitch; the coarse sponge is stiffer (docs/softbody.md measures what it changes).
        depth_noise: the top camera's depth noise (:class:`~dom_tasks.scene.depth_noise.DepthNoiseOptions`, or a
            mapping of its keys, e.g. a config's ``configs/depth_noise/d435.yaml``), None (the default) for none:
            a D435-class camera's axial noise, flying pixels, holes and quantisation on the depth before it
            becomes points, in the ManiSkill env's ``pointcloud`` observations and target clouds and the batched
            env's ray-cast ones; each frame's noise seeded by the episode's seed and step
            (:func:`~dom_tasks.scene.depth_noise.depth_noise_rng`; so a state restored into an env whose episode
            had another seed is seen with that episode's noise).
    """

    joint_speed_clip: float = PAPER_JOINT_SPEED_CLIP
    control_freq: int = 10
    camera_width: int = 320
    camera_height: int = 240
    fem_device: str = "cpu"
    youngs_modulus: float = 50e3
    poisson_ratio: float = 0.3
    density: float = 40.0
    target_scale: float = 1.0
    stage_switch: StageSwitch = "ground_truth"
    fem_max_substeps: int = SolverSettings.max_substeps
    fem_time_budget_s: float | None = 1.0
    mesh_pitch: float = 0.01
    depth_noise: DepthNoiseOptions | None = None

    def __post_init__(self):
        owner = type(self).__name__
        for name in ("joint_speed_clip", "youngs_modulus", "poisson_ratio", "density", "target_scale"):
            require(name, getattr(self, name), is_finite(getattr(self, name)), "a finite number", owner)
        for name in ("control_freq", "camera_width", "camera_height", "fem_max_substeps"):
            value = getattr(self, name)
            require(name, value, is_integer(value) and value > 0, "a positive integer", owner)
        budget = self.fem_time_budget_s
        require("fem_time_budget_s", budget, budget is None or is_positive(budget),
                "a positive finite number of seconds, or None (no budget)", owner)
        require("target_scale", self.target_scale, self.target_scale >= 0, ">= 0", owner)
        require("mesh_pitch", self.mesh_pitch, is_positive(self.mesh_pitch) and self.mesh_pitch <= 0.04,
                "a pitch in (0, 0.04] m (the sponges are 4 cm thick)", owner)
        require("fem_device", self.fem_device, isinstance(self.fem_device, str) and FEM_DEVICE.fullmatch(
            self.fem_device) is not None, '"cpu", "cuda" or "cuda:N"', owner)
        require("stage_switch", self.stage_switch, self.stage_switch in STAGE_SWITCHES, f"one of {STAGE_SWITCHES}",
                owner)
        for check in (lambda: self.arm, lambda: self.material, self._take_depth_noise):  # their own checks
            try:
                check()
            except ValueError as err:
                raise ValueError(f"{type(self).__name__}: {err}") from None

    def _take_depth_noise(self) -> None:
        """:attr:`depth_noise` as options (a mapping made them; checked by them)."""
        object.__setattr__(self, "depth_noise", DepthNoiseOptions.of(self.depth_noise))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """The option names, in declaration order."""
        return tuple(field.name for field in fields(cls))

    @classmethod
    def from_keywords(cls, keywords: Mapping[str, Any], owner: str | None = None,
                      others: tuple[str, Collection[str]] | None = None) -> SpongeTaskOptions:
        """The task options among an env's keyword arguments ``keywords``, validated without building anything.

        Args:
            keywords: the env's keywords: task options, and the names of ``others``.
            owner: prefixes the TypeError (``"{owner}: "``; the env's class name).
            others: (who takes them, their names): the keywords besides the task options that the env takes
                (``("ManiSkill", ...)``); None: task options only.

        Raises:
            TypeError: for a keyword that is neither, naming it and the valid ones: ``unknown task option(s)
                [...]; task options: [...]`` without ``others``, ``unknown option(s) [...]; task options: [...];
                {who} options: [...]`` with them.
            ValueError: for an invalid value (see the class).
        """
        names = cls.names()
        taken = set(names) | set(others[1] if others else ())
        unknown = set(keywords) - taken
        if unknown:
            what = "option(s)" if others else "task option(s)"
            beside = f"; {others[0]} options: {sorted(others[1])}" if others else ""
            raise TypeError(f"{owner + ': ' if owner else ''}unknown {what} {sorted(unknown)}; task options: "
                            f"{sorted(names)}{beside}")
        return cls(**{name: keywords[name] for name in names if name in keywords})

    @property
    def arm(self) -> type[UR3]:
        """The UR3 agent class with this ``joint_speed_clip`` (its uid stays ``"ur3"``)."""
        return UR3.with_joint_speed_clip(self.joint_speed_clip)

    @property
    def camera_pixels(self) -> int:
        """The top camera's pixel count, ``camera_width * camera_height`` (row-major pixel indices are below it)."""
        return self.camera_width * self.camera_height

    @property
    def material(self) -> NeoHookeanMaterial:
        """The sponge's material."""
        return NeoHookeanMaterial(self.youngs_modulus, self.poisson_ratio, self.density)

    @property
    def fem_reset_time_budget_s(self) -> float | None:
        """s, the time budget of the solves at reset: the larger of :attr:`fem_time_budget_s` and the solver's
        default (:attr:`SolverSettings.time_budget <dom_tasks.softbody.SolverSettings.time_budget>`, sized
        for a jump to a stage target); None if :attr:`fem_time_budget_s` is None."""
        default = SolverSettings.time_budget
        if self.fem_time_budget_s is None or default is None:
            return None
        return max(float(self.fem_time_budget_s), default)

    def solver_settings(self) -> SolverSettings:
        """The FEM solver's settings for a control step: the solver's defaults with this ``fem_max_substeps``
        and ``fem_time_budget_s``."""
        budget = None if self.fem_time_budget_s is None else float(self.fem_time_budget_s)
        return SolverSettings(max_substeps=int(self.fem_max_substeps), time_budget=budget)
