"""The soft-body benchmark's motions and measurement, runnable against another revision of dom.

:func:`measure_solves` grasps a task sponge at two ends, settles it under gravity and moves one grasp
1.5 mm per control step along a fixed oblique line (a typical step), timing every ``solve``. It uses only
the public API that dom's solver has had since its first version (``SoftBodySim``, ``SolverSettings``, the
sponge presets, ``add_grasp``, ``solve``), so that this file, loaded with an older revision's ``dom_tasks``
first on the path, measures that revision's solver on the same motions. :func:`run_in_tree` does that in a
subprocess, and ``tools/bench_softbody.py --baseline REV`` compares a ``git archive`` of REV's ``dom_tasks``
with this checkout so (the ratios of issue 34). Times are wall and thread-CPU seconds per solve (the thread
time is less hit by other load on a shared machine), on one core (the worker's BLAS has one thread).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from typing import NamedTuple

import numpy as np

try:
    from dom_tasks.common.atomic_files import write_atomically
except ImportError:  # an older revision's dom_tasks (before atomic_files): run_in_tree's worker loads this checkout's
    write_atomically = None

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
STEP = 0.0015  # m per control step
DIRECTION = np.array([0.8, 0.0, 0.6])  # the moving grasp's direction (unit)
PRESET_NAMES = ("slit", "square_hole", "L")


class SolveTimes(NamedTuple):
    """One run of :func:`measure_solves`, per control step (steps,) each.

    Attributes:
        wall_s: wall seconds of each solve.
        thread_s: CPU seconds of the solving thread.
        iterations: Newton iterations.
        converged: every env converged.
        positions: (steps, num_envs, N, 3) node positions after each solve, m.
        num_nodes, num_tets: the mesh's size.
        source: the ``dom_tasks`` package the solver came from (its directory).
    """

    wall_s: np.ndarray
    thread_s: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    positions: np.ndarray
    num_nodes: int
    num_tets: int
    source: str

    def save(self, path: str) -> None:
        """Write the fields to ``path`` (.npz), atomically."""
        write_atomically(path, lambda file: np.savez(file, **self._asdict()))

    @classmethod
    def load(cls, path: str) -> SolveTimes:
        with np.load(path) as data:
            return cls(**{name: (data[name] if data[name].ndim else data[name].item()) for name in cls._fields})


def make_sponge(preset: str, pitch: float):
    """The tet mesh of task sponge ``preset`` (one of :data:`PRESET_NAMES`) at voxel ``pitch`` m."""
    from dom_tasks.softbody import sponge_l, sponge_slit, sponge_square_hole

    makers = {"slit": sponge_slit, "square_hole": sponge_square_hole, "L": sponge_l}
    if preset not in makers:
        raise ValueError(f"unknown sponge preset {preset!r}; choose one of {PRESET_NAMES}")
    return makers[preset](pitch=pitch)


def grasp_regions(preset: str, mesh) -> tuple[np.ndarray, np.ndarray]:
    """The node ids of the two grasps: the far ends of the L's arms, else both ends along x (1.5 cm wide)."""
    if preset == "L":
        return mesh.end_nodes(axis=0, side=+1, width=0.015), mesh.end_nodes(axis=1, side=+1, width=0.015)
    return mesh.end_nodes(axis=0, side=-1, width=0.015), mesh.end_nodes(axis=0, side=+1, width=0.015)


def grasp_targets(num_envs: int, steps: int) -> np.ndarray:
    """(steps, num_envs, 2, 7): grasp 1 moves :data:`STEP` per step along :data:`DIRECTION`, grasp 0 rests."""
    targets = np.tile(np.stack([IDENTITY, IDENTITY]), (steps, num_envs, 1, 1))
    targets[:, :, 1, :3] += (np.arange(1, steps + 1) * STEP)[:, None, None] * DIRECTION
    return targets


TURN = 0.3  # rad per control step: the turning motion's change of heading (the batched bench's sine pattern's rate)


def turning_targets(num_envs: int, steps: int) -> np.ndarray:
    """(steps, num_envs, 2, 7): grasp 1 moves :data:`STEP` per step on a circle in the x-z plane, its heading
    turning by :data:`TURN` per step, and turns about z by 0.2 degrees per step; grasp 0 rests."""
    heading = TURN * np.arange(1, steps + 1)
    path = STEP * np.cumsum(np.stack([np.cos(heading), np.zeros(steps), np.sin(heading)], axis=1), axis=0)
    half_turn = 0.5 * np.radians(0.2) * np.arange(1, steps + 1)
    targets = np.tile(np.stack([IDENTITY, IDENTITY]), (steps, num_envs, 1, 1))
    targets[:, :, 1, :3] += path[:, None]
    targets[:, :, 1, 3] = np.cos(half_turn)[:, None]
    targets[:, :, 1, 6] = np.sin(half_turn)[:, None]
    return targets


def measure_solves(preset: str, pitch: float = 0.01, steps: int = 30, num_envs: int = 1,
                   linear_solver: str = "auto", device: str = "cpu") -> SolveTimes:
    """Settle ``preset``'s sponge (``num_envs`` copies) under gravity, then time ``steps`` control-step solves
    (:func:`grasp_targets`) with the default settings but no time budget (a measurement)."""
    import warp as wp

    import dom_tasks
    from dom_tasks.softbody import SoftBodySim, SolverSettings

    wp.config.quiet = True
    wp.init()
    mesh = make_sponge(preset, pitch)
    sim = SoftBodySim(mesh, device=device, num_envs=num_envs,
                      settings=SolverSettings(linear_solver=linear_solver, time_budget=None))
    for nodes in grasp_regions(preset, mesh):
        sim.add_grasp(nodes, IDENTITY)
    sim.solve(np.tile(np.stack([IDENTITY, IDENTITY]), (num_envs, 1, 1)))  # settle under gravity
    rows, positions = [], []
    for target in grasp_targets(num_envs, steps):
        thread_start = time.thread_time()
        status = sim.solve(target)
        rows.append((status.wall_time, time.thread_time() - thread_start, status.iterations,
                     bool(np.all(status.converged))))
        positions.append(sim.positions)
    wall, thread, iterations, converged = (np.array(column) for column in zip(*rows, strict=True))
    return SolveTimes(wall, thread, iterations, converged, np.array(positions), int(mesh.vertices.shape[0]),
                      int(mesh.tets.shape[0]), str(dom_tasks.__path__[0]))


def run_in_tree(tree: str, out: str, preset: str, pitch: float = 0.01, steps: int = 30, num_envs: int = 1,
                linear_solver: str = "auto") -> SolveTimes:
    """:func:`measure_solves` in a fresh one-core process whose ``dom_tasks`` is the one in directory ``tree``
    (this file is loaded by path, so an older tree needs no copy of it); the result is saved to ``out``
    (.npz) and returned. RuntimeError with the worker's output if it fails or imported another dom_tasks."""
    code = ("import importlib.util, sys\n"
            "def load(name, path):\n"
            "    spec = importlib.util.spec_from_file_location(name, path)\n"
            "    module = importlib.util.module_from_spec(spec)\n"
            "    spec.loader.exec_module(module)\n"
            "    return module\n"
            "bench = load('dom_softbody_benchmark', sys.argv[1])\n"
            "if bench.write_atomically is None:\n"
            "    bench.write_atomically = load('dom_atomic_files', sys.argv[2]).write_atomically\n"
            "bench.main(sys.argv[3:])")
    atomic_files = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "common",
                                "atomic_files.py")
    one_core = {name: "1" for name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    env = {**os.environ, **one_core, "PYTHONPATH": os.path.abspath(tree)}
    arguments = [os.path.abspath(__file__), atomic_files, preset, str(pitch), str(steps), str(num_envs), linear_solver,
                 os.path.abspath(out)]
    done = subprocess.run([sys.executable, "-c", code, *arguments], cwd=tree, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"the benchmark of {tree} failed (exit {done.returncode}):\n{done.stderr[-4000:]}")
    result = SolveTimes.load(out)
    if os.path.realpath(result.source) != os.path.realpath(os.path.join(tree, "dom_tasks")):
        raise RuntimeError(f"the benchmark of {tree} imported dom_tasks from {result.source}")
    return result


def main(argv: list[str]) -> None:
    """The worker of :func:`run_in_tree`: ``preset pitch steps num_envs linear_solver out.npz``."""
    preset, pitch, steps, envs, solver, out = argv
    measure_solves(preset, float(pitch), int(steps), int(envs), solver).save(out)


class Comparison(NamedTuple):
    """A sponge's solves at a baseline revision and in this checkout, on the same bench motion.

    Attributes:
        preset, pitch: the sponge (:data:`PRESET_NAMES`) and its voxel pitch, m.
        num_nodes: its mesh's nodes.
        baseline, current: the two :class:`SolveTimes`.
    """

    preset: str
    pitch: float
    num_nodes: int
    baseline: SolveTimes
    current: SolveTimes

    @property
    def speedup(self) -> float:
        """Baseline median wall time over this checkout's."""
        return float(np.median(self.baseline.wall_s) / np.median(self.current.wall_s))

    @property
    def max_difference_mm(self) -> float:
        """The largest distance of a node between the two runs' equilibria, over all steps, mm."""
        return float(np.abs(self.current.positions - self.baseline.positions).max() * 1e3)

    def row(self) -> dict:
        """The comparison as a JSON-able row (times in ms)."""
        b, c = self.baseline, self.current
        return dict(preset=self.preset, pitch=self.pitch, nodes=self.num_nodes,
                    baseline_median_ms=1e3 * float(np.median(b.wall_s)), median_ms=1e3 * float(np.median(c.wall_s)),
                    baseline_mean_ms=1e3 * float(b.wall_s.mean()), mean_ms=1e3 * float(c.wall_s.mean()),
                    baseline_thread_median_ms=1e3 * float(np.median(b.thread_s)),
                    thread_median_ms=1e3 * float(np.median(c.thread_s)), speedup=self.speedup,
                    baseline_iterations=float(b.iterations.mean()), iterations=float(c.iterations.mean()),
                    max_difference_mm=self.max_difference_mm,
                    all_converged=bool(b.converged.all() and c.converged.all()))


def extract_revision(revision: str, directory: str, repository: str = ".") -> str:
    """``git archive`` of ``revision``'s ``dom_tasks`` into ``directory`` (new or empty: nothing there is
    overwritten); returns it. RuntimeError naming git's complaint when the revision is unknown."""
    os.makedirs(directory, exist_ok=True)
    if os.listdir(directory):
        raise RuntimeError(f"{directory} is not empty: extract a revision into a new directory")
    archive = subprocess.run(["git", "-C", repository, "archive", revision, "dom_tasks"], capture_output=True)
    if archive.returncode != 0:
        raise RuntimeError(f"git archive {revision} failed: {archive.stderr.decode().strip()}")
    subprocess.run(["tar", "-x", "-C", directory], input=archive.stdout, check=True)
    return directory


def compare(baseline_tree: str, work_dir: str, sponges: list[tuple[str, float]], steps: int = 30, repeats: int = 1,
            progress=print) -> list[Comparison]:
    """For each (preset, pitch) of ``sponges``, :func:`run_in_tree` of ``baseline_tree`` and of this checkout,
    alternately ``repeats`` times (so that both see the same load), results saved under ``work_dir``; the
    repeats' solves are pooled (the equilibria are the first run's: every run solves the same steps)."""
    here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    comparisons = []
    for preset, pitch in sponges:
        progress(f"{preset} at pitch {pitch:g} m: baseline, then this checkout, {repeats} time(s), {steps} solves each")
        runs = _alternate(baseline_tree, here, work_dir, preset, pitch, steps, repeats)
        pooled = [_pool(runs[label]) for label in ("baseline", "current")]
        comparisons.append(Comparison(preset, pitch, pooled[1].num_nodes, *pooled))
    return comparisons


def _alternate(baseline_tree: str, here: str, work_dir: str, preset: str, pitch: float, steps: int,
               repeats: int) -> dict[str, list[SolveTimes]]:
    runs: dict[str, list[SolveTimes]] = {"baseline": [], "current": []}
    for repeat in range(repeats):
        for label, tree in (("baseline", baseline_tree), ("current", here)):
            out = os.path.join(work_dir, f"{label}-{preset}-{pitch:g}-{repeat}.npz")
            runs[label].append(run_in_tree(tree, out, preset, pitch, steps))
    return runs


def _pool(runs: list[SolveTimes]) -> SolveTimes:
    """One :class:`SolveTimes` of several runs of the same steps: their times pooled, the first run's positions."""
    first = runs[0]
    return first._replace(**{name: np.concatenate([getattr(run, name) for run in runs])
                             for name in ("wall_s", "thread_s", "iterations", "converged")})
