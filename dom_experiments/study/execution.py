"""Running a study's trials as Ray tasks: one trial per task, on workers that each hold one env.

Each worker is a Ray actor (a process: ``physx_cpu`` holds one env per process) that keeps its env and extractors
between trials and runs one trial per call through the runner's own :func:`~dom_experiments.loop.runner.run_one_trial`
(the same code, files and logs as ``tools/run.py``). The driver hands an idle worker a trial of the env it holds
when one is left (an env is made again only when a worker moves to another task), writes each cell's summary once
its trials are in, and records a worker that dies mid-trial (killed, out of memory) as that trial's crash in its
``error.txt``; a fresh worker takes its place and the others go on.

Why Ray's core API and not Hydra's Ray launcher: the launcher (hydra-ray-launcher 1.2.2, 2022) pins Ray versions
long gone and launches whole Hydra jobs (one experiment per process, no resume); a study needs a task per trial,
a long-lived env per worker, a resume that keeps finished trials and a crash record per trial.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from dom_experiments.loop.runner import (
    check_settings,
    crashed_result,
    finish_run,
    finished_trial,
    make_extractor,
    open_run,
    trial_config,
    trial_dir,
)
from dom_experiments.storage.files import write_text
from dom_experiments.study.grid import Cell, StudySpec, record_study
from dom_tasks.common.checks import is_integer, is_positive, require, require_integer

log = logging.getLogger(__name__)

THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
"""Environment variables that cap a worker's BLAS/OpenMP threads (set to ``threads_per_worker``)."""


@dataclass(frozen=True)
class ExecutionOptions:
    """Where and how wide a study runs (``study.workers``, ``study.threads_per_worker``, ``study.ray_address``).

    Attributes:
        workers: trials run at once (>= 1); None: every CPU Ray has (this machine's cores, or the cluster's)
            divided by ``threads_per_worker``. Never more than the trials left.
        threads_per_worker: CPU threads of each worker (torch, OpenMP, BLAS; >= 1): with the default 1, N workers
            keep N cores busy without oversubscribing them.
        ray_address: None: start a local Ray on this machine (``ray.init()``); ``"auto"`` or ``"host:port"``: join a
            cluster started with ``ray start --head`` / ``ray start --address=...`` (its address and nodes are
            logged before any worker starts). Every node needs this checkout and its venv at the same path (the
            workers import dom and read models/ relative to it).
        worker_start_timeout_s: s, how long the workers may take to start (> 0): past it the study stops with an
            error saying where they were to start, before anything of the study is written.
    """

    workers: int | None = None
    threads_per_worker: int = 1
    ray_address: str | None = None
    worker_start_timeout_s: float = 180.0

    def __post_init__(self):
        require("study.workers", self.workers, self.workers is None or (is_integer(self.workers) and self.workers >= 1),
                "an integer >= 1 or null")
        require_integer("study.threads_per_worker", self.threads_per_worker, 1)
        require("study.worker_start_timeout_s", self.worker_start_timeout_s, is_positive(self.worker_start_timeout_s),
                "a positive number of seconds")

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any]) -> ExecutionOptions:
        """From the resolved ``study`` config node (its ``workers``, ``threads_per_worker``, ``ray_address``)."""
        return cls(workers=cfg.get("workers"), threads_per_worker=cfg.get("threads_per_worker", 1),
                   ray_address=cfg.get("ray_address"),
                   worker_start_timeout_s=cfg.get("worker_start_timeout_s", cls.worker_start_timeout_s))


@dataclass(frozen=True)
class TrialJob:
    """One trial of a study: trial ``index`` (seed ``seed``) of cell ``cell``, whose experiment is ``cfg``."""

    cell: Cell
    cfg: dict
    run_dir: Path
    index: int
    seed: int

    @property
    def env_key(self) -> str:
        """What makes the env: jobs with equal keys can share a worker's env."""
        task = self.cfg["task"]
        return json.dumps([task["env_id"], task["env_kwargs"], self.cfg["stage_switch"]], sort_keys=True)


@dataclass(frozen=True)
class StudyEvent:
    """What the driver reports of a trial: ``"started"`` on a worker, ``"finished"`` (its result holds the
    metrics, or a FEM failure's), ``"crashed"`` (an exception, or the worker died: ``error`` says which)."""

    kind: Literal["started", "finished", "crashed"]
    job: TrialJob
    worker_pid: int
    result: dict | None = None
    error: str | None = None


@dataclass
class StudyRun:
    """What a study run did.

    Attributes:
        study_dir: the study directory.
        trials: trials in the grid; ``already_done``: found finished (resume) and kept; ``ran``: run now;
        crashed: of those run now, how many crashed (worker deaths included); ``workers``: Ray workers used
        (0 when nothing was left to run); ``wall_s``: wall time of the run, s (Ray's start included);
        summaries: the summary of each cell completed in this run (cell name -> its ``summary.json``).
        trial_wall_s: wall time of each trial run now, s, from its hand-over to a worker to its result (an env
            made for it included).
    """

    study_dir: Path
    trials: int
    already_done: int
    ran: int = 0
    crashed: int = 0
    workers: int = 0
    wall_s: float = 0.0
    summaries: dict[str, dict] = field(default_factory=dict)
    trial_wall_s: list[float] = field(default_factory=list)


class TrialWorker:
    """A Ray actor's state: one env (remade only for another task) and the extractors it has made.

    Args:
        threads: CPU threads for torch (the BLAS/OpenMP ones are capped by the actor's environment variables).
        cwd: the driver's working directory (relative paths in configs, e.g. models/, are read from it).
    """

    def __init__(self, threads: int, cwd: str):
        import torch

        os.chdir(cwd)
        torch.set_num_threads(threads)
        self.env, self.env_key = None, None
        self.extractors: dict[str, Any] = {}

    def pid(self) -> int:
        """The worker's process id."""
        return os.getpid()

    def run(self, job: TrialJob) -> dict:
        """Run one trial (:func:`~dom_experiments.loop.runner.run_one_trial`, progress off); returns its metrics."""
        import perception
        from dom_experiments.loop.runner import make_env, run_one_trial

        if self.env_key != job.env_key:
            if self.env is not None:
                self.env.close()
                self.env, self.env_key = None, None
            self.env, self.env_key = make_env(job.cfg), job.env_key
        key = json.dumps(job.cfg["perception"], sort_keys=True)
        if key not in self.extractors:  # the driver's open_run checked it is trained, for this task
            self.extractors[key] = perception.make(job.cfg["perception"])
        config = trial_config(job.cfg, job.index)
        return run_one_trial(job.cfg, job.run_dir, job.index, config, self.env, self.extractors[key],
                             progress=False)


def check_study(spec: StudySpec) -> list[dict]:
    """Compose and check every cell's experiment (:func:`~dom_experiments.loop.runner.check_settings`, each extractor
    once), writing nothing; returns the experiments in the grid's order. Fails naming a bad option or value."""
    experiments = [spec.experiment(cell) for cell in spec.cells()]
    checked = set()
    for cfg in experiments:
        check_settings(cfg)
        key = json.dumps([cfg["perception"], cfg["task"]["name"], cfg["force_task_mismatch"],
                          *(cfg.get(k) for k in ("cloud_sampling", "cloud_resamples", "force_contract"))],
                         sort_keys=True)
        if key not in checked:
            make_extractor(cfg)
            checked.add(key)
    return experiments


def open_study(spec: StudySpec, study_dir: Path, experiments: list[dict] | None = None
               ) -> tuple[list[TrialJob], dict[str, list[dict | None]], dict[str, dict]]:
    """Check the grid (``experiments``: :func:`check_study`'s, made here when None), record it in ``study_dir`` (or
    check a resumed one holds the same) and open each cell's run directory
    (:func:`~dom_experiments.loop.runner.open_run`: a cell holding another experiment is refused naming the keys).
    Returns the trials left to run, cell by cell
    (a trial whose files do not load is set aside and left: :func:`~dom_experiments.loop.runner.finished_trial`), per
    cell the results found (None where a trial is left), and each cell's experiment config as its run records it
    (by cell name)."""
    cells = spec.cells()
    experiments = check_study(spec) if experiments is None else experiments
    record_study(spec, study_dir)
    jobs, found, opened = [], {}, {}
    for cell, cfg in zip(cells, experiments, strict=True):
        run_dir = study_dir / cell.name
        run = open_run(cfg, run_dir)
        opened[cell.name] = run.cfg
        found[cell.name] = []
        for index in range(run.trials):
            seed = run.trial(index).seed
            found[cell.name].append(finished_trial(trial_dir(run_dir, index, seed)))
            if found[cell.name][-1] is None:
                jobs.append(TrialJob(cell=cell, cfg=run.cfg, run_dir=run_dir, index=index, seed=seed))
    return jobs, found, opened


def trials_left(spec: StudySpec, study_dir: Path) -> int:
    """How many trials of the grid have no ``metrics.json`` in ``study_dir`` yet (reads only: what sizes the worker
    pool before anything is written)."""
    return sum(not (trial_dir(study_dir / cell.name, index, spec.seed + index) / "metrics.json").exists()
               for cell in spec.cells() for index in range(spec.seeds))


def run_study(spec: StudySpec, study_dir: Path, options: ExecutionOptions = ExecutionOptions(),
              progress: bool = True, on_event: Callable[[StudyEvent], None] | None = None) -> StudyRun:
    """Run every trial of ``spec`` not yet finished in ``study_dir`` on Ray workers; write each cell's summary
    (``summary.json``, ``summary.md``, as ``tools/run.py`` does) once its trials are in.

    ``progress``: the bar over all trials and a line per finished cell (:class:`StudyProgress`); ``on_event`` hears
    of every trial started, finished or crashed (:class:`StudyEvent`), and the log (``study.log``) records each.
    Uses the running Ray if there is one (then leaves it running), else starts one (``options.ray_address``) and
    shuts it down at the end. The grid is checked, and Ray and its workers are up, before anything is written: a
    study refused by either leaves no directory.
    """
    import ray

    start = time.perf_counter()
    experiments = check_study(spec)
    started_ray = False
    pool = None
    try:
        left = trials_left(spec, study_dir)
        if left:  # Ray and its workers up before anything is written: a study they refuse leaves nothing
            started_ray = _start_ray(options)
            pool = _WorkerPool(options, _worker_count(options, left))
        jobs, found, cfgs = open_study(spec, study_dir, experiments)
        run = StudyRun(study_dir=study_dir, trials=sum(len(r) for r in found.values()),
                       already_done=sum(r is not None for results in found.values() for r in results))
        for name, results in found.items():  # finished before its summary was written (the driver stopped there)
            if all(r is not None for r in results) and not (study_dir / name / "summary.json").exists():
                run.summaries[name] = finish_run(cfgs[name], study_dir / name, results)
        if jobs and pool is None:  # trials whose files did not load, set aside to run again
            started_ray = _start_ray(options)
            pool = _WorkerPool(options, _worker_count(options, len(jobs)))
        if jobs:
            run.workers = pool.size
            _run_jobs(ray, jobs, found, cfgs, pool, run, progress, on_event)
    finally:
        if started_ray:
            ray.shutdown()
    run.wall_s = time.perf_counter() - start
    return run


def _run_jobs(ray, jobs: list[TrialJob], found: dict[str, list[dict | None]], cfgs: dict[str, dict],
              pool: _WorkerPool, run: StudyRun, progress: bool, on_event: Callable[[StudyEvent], None] | None) -> None:
    """Hand ``jobs`` to ``pool``'s workers as they come free, recording each result in ``found`` and ``run`` and
    each cell's summary once its trials are in."""
    from dom_experiments.study.progress import StudyProgress

    bar = StudyProgress(run.trials, run.already_done, disable=not progress)
    try:
        queue = deque(jobs)
        in_flight: dict[Any, tuple[Any, TrialJob, float]] = {}
        while queue or in_flight:
            for worker in pool.idle():
                if not queue:
                    break
                job = _take(queue, pool.env_key(worker))
                in_flight[pool.submit(worker, job)] = (worker, job, time.perf_counter())
                _report(bar, on_event, StudyEvent("started", job, pool.pid(worker)))
            ready, _ = ray.wait(list(in_flight), num_returns=1)
            worker, job, handed_over = in_flight.pop(ready[0])
            event = _collect(ray, ready[0], worker, job, pool)
            run.trial_wall_s.append(time.perf_counter() - handed_over)
            run.ran += 1
            run.crashed += event.kind == "crashed"
            found[job.cell.name][job.index] = event.result
            _report(bar, on_event, event)
            results = found[job.cell.name]
            if all(r is not None for r in results):
                summary = finish_run(cfgs[job.cell.name], job.run_dir, results)
                run.summaries[job.cell.name] = summary
                bar.cell(job.cell.name, summary)
    finally:
        bar.close()


def _start_ray(options: ExecutionOptions) -> bool:
    """Start or join Ray unless this process already runs one; returns whether it did (then it shuts it down)."""
    import ray

    if ray.is_initialized():
        return False
    _init_ray(options)
    return True


def _init_ray(options: ExecutionOptions) -> None:
    """A local Ray sized for the workers, or the cluster at ``options.ray_address``: its address is logged before
    joining and its nodes right after, before any worker starts."""
    import ray

    if options.ray_address is None:
        cpus = (options.workers or max(1, (os.cpu_count() or 1) // options.threads_per_worker)) \
            * options.threads_per_worker
        ray.init(num_cpus=cpus, include_dashboard=False, log_to_driver=True)
        return
    log.warning(f"study.ray_address={options.ray_address}: joining the Ray cluster at "
                f"{_cluster_address(options.ray_address)}; the study's workers will run on its nodes")
    ray.init(address=options.ray_address, log_to_driver=True)
    nodes = [node for node in ray.nodes() if node.get("Alive")]
    log.warning(f"joined: {len(nodes)} node(s): " + ", ".join(
        f"{node.get('NodeManagerAddress')} ({node.get('Resources', {}).get('CPU', 0):g} CPU)" for node in nodes))


def _cluster_address(address: str) -> str:
    """What ``ray.init(address=...)`` will join: ``auto`` is looked up as Ray does (``RAY_ADDRESS``, then the
    cluster ``ray start`` last left on this machine)."""
    if address != "auto":
        return address
    try:
        from ray._private.services import canonicalize_bootstrap_address

        return str(canonicalize_bootstrap_address(address)) + " (auto)"
    except Exception:  # a Ray without the lookup: ray.init says it itself
        return "auto (RAY_ADDRESS, or the cluster `ray start` left on this machine)"


def _worker_count(options: ExecutionOptions, jobs: int) -> int:
    import ray

    if options.workers is not None:
        return min(options.workers, jobs)
    cpus = int(ray.cluster_resources().get("CPU", 1))
    return max(1, min(jobs, cpus // options.threads_per_worker))


def _take(queue: deque[TrialJob], env_key: str | None) -> TrialJob:
    """The next job for a worker holding ``env_key``'s env: the first of the same env, else the first."""
    for i, job in enumerate(queue):
        if job.env_key == env_key:
            del queue[i]
            return job
    return queue.popleft()


def _collect(ray, ref, worker, job: TrialJob, pool: _WorkerPool) -> StudyEvent:
    """The event of a returned trial; a trial whose worker died, or whose call raised outside the runner's own
    crash record, is recorded as crashed (``error.txt``), and a dead worker is replaced."""
    pid = pool.pid(worker)
    try:
        result = ray.get(ref)
    except ray.exceptions.RayActorError as err:
        pool.replace(worker)
        return _crash(job, pid, f"the worker (pid {pid}) died during this trial: {err}")
    except ray.exceptions.RayTaskError as err:  # e.g. the env could not be made: the worker lives on
        pool.done(worker, None)
        return _crash(job, pid, str(err))
    pool.done(worker, job)
    kind = "crashed" if result.get("crashed") else "finished"
    error = None
    if kind == "crashed":
        error = (trial_dir(job.run_dir, job.index, job.seed) / "error.txt").read_text()
    return StudyEvent(kind, job, pid, result=result, error=error)


def _crash(job: TrialJob, pid: int, error: str) -> StudyEvent:
    trial = trial_dir(job.run_dir, job.index, job.seed)
    trial.mkdir(exist_ok=True)
    write_text(trial / "error.txt", error + "\n")
    return StudyEvent("crashed", job, pid, result=crashed_result(job.seed), error=error)


def _report(bar, on_event: Callable[[StudyEvent], None] | None, event: StudyEvent) -> None:
    job = event.job
    what = f"{job.cell.name} trial {job.index} (seed {job.seed}) on worker {event.worker_pid}: {event.kind}"
    if event.kind == "finished":
        log.info(f"{what}, {event.result.get('outcome')}")
    elif event.kind == "crashed":
        lines = (event.error or "").strip().splitlines()
        log.error(f"{what}: {lines[-1] if lines else 'no error recorded'}")
    else:
        log.info(what)
    bar.event(event)
    if on_event is not None:
        on_event(event)


class _WorkerPool:
    """The Ray actors of a study, their process ids and the env each holds; a dead one is replaced."""

    def __init__(self, options: ExecutionOptions, size: int):
        import ray

        threads = str(options.threads_per_worker)
        self._actor = ray.remote(TrialWorker).options(
            num_cpus=options.threads_per_worker, max_restarts=0,
            runtime_env={"env_vars": {name: threads for name in THREAD_VARIABLES}})
        self._args = (options.threads_per_worker, os.getcwd())
        self._timeout_s = options.worker_start_timeout_s
        self._where = options.ray_address or "this machine's Ray"
        self._workers: dict[Any, dict] = {}
        self._start(size)

    @property
    def size(self) -> int:
        return len(self._workers)

    def _start(self, count: int) -> None:
        """Start ``count`` workers at once (their imports overlap) and wait until each is up (``RuntimeError``
        after ``worker_start_timeout_s``, the workers killed)."""
        import ray

        actors = [self._actor.remote(*self._args) for _ in range(count)]
        try:
            pids = ray.get([actor.pid.remote() for actor in actors], timeout=self._timeout_s)
        except ray.exceptions.GetTimeoutError:
            for actor in actors:
                ray.kill(actor)
            raise RuntimeError(
                f"{count} study worker(s) did not start within study.worker_start_timeout_s={self._timeout_s:g} s on "
                f"{self._where} (cluster resources: {ray.cluster_resources()}): every node needs free CPUs "
                f"(study.threads_per_worker each) and this checkout with its venv at {os.getcwd()}; `ray status` "
                "shows the cluster") from None
        for actor, pid in zip(actors, pids, strict=True):
            self._workers[actor] = {"pid": pid, "env_key": None, "busy": False}

    def idle(self) -> list:
        return [worker for worker, state in self._workers.items() if not state["busy"]]

    def pid(self, worker) -> int:
        return self._workers[worker]["pid"]

    def env_key(self, worker) -> str | None:
        return self._workers[worker]["env_key"]

    def submit(self, worker, job: TrialJob):
        self._workers[worker]["busy"] = True
        return worker.run.remote(job)

    def done(self, worker, job: TrialJob | None) -> None:
        """``worker`` is free again, holding ``job``'s env (None: unknown, after a call that raised)."""
        self._workers[worker].update(busy=False, env_key=None if job is None else job.env_key)

    def replace(self, worker) -> None:
        del self._workers[worker]
        self._start(1)
