"""Run an experiment: N seeded trials of one task + perception + controller; logs, metrics, figures, summary.

Layout of a run directory (new per run; an existing one is only ever resumed, never overwritten)::

    experiment.yaml          the resolved config
    trial_000_seed0/         log.npz, metrics.json, error_norm.png, trajectories.png, axis_errors.png
                             (or error.txt if the trial crashed)
    summary.json, summary.md
"""

from __future__ import annotations

import itertools
import logging
import time
import traceback
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import yaml
from mani_skill.utils.registration import REGISTERED_ENVS
from tqdm import tqdm

import control_plugins
import dom_tasks.envs  # noqa: F401  (registers the tasks)
import perception
from dom_experiments.config.plugin_schema import refuse_unknown_keys, schema_defaults
from dom_experiments.loop.failures import FemFailure
from dom_experiments.loop.features import FeatureReader
from dom_experiments.loop.figures import trial_figures
from dom_experiments.loop.input_contract import reading_of
from dom_experiments.loop.metrics import (
    LOG_COLUMNS,
    STEADY_WINDOW_S,
    failed_metrics,
    read_metrics,
    summarize,
    trial_metrics,
)
from dom_experiments.loop.schema import ExperimentSchema
from dom_experiments.loop.trial import TrialConfig, run_trial
from dom_experiments.storage.files import read_npz, write_json, write_npz, write_text
from dom_tasks.common.checks import is_integer, require
from dom_tasks.common.plain import plain
from dom_tasks.real.options import RealEnvOptions

EXPERIMENT_FILE = "experiment.yaml"
"""The resolved config of a run, in its directory: what a resume is checked against."""


MAX_TRIALS = 100_000
"""The most trials one run may ask for: a count beyond it is a typo, refused at the door."""
TRIAL_FILES = ("log.npz", "metrics.json", "error.txt", "error_norm.png", "trajectories.png", "axis_errors.png")
"""What a trial writes into its directory: what a re-run sets aside (:func:`finished_trial`)."""

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class OpenedRun:
    """A run checked at the door and recorded in its directory (:func:`open_run`).

    Attributes:
        cfg: the resolved experiment config; ``run_dir``: its directory; ``trials``: how many trials it has;
        extractor: its keypoint extractor, checked to be trained (for the task).
    """

    cfg: Mapping[str, Any]
    run_dir: Path
    trials: int
    extractor: perception.KeypointExtractor

    def trial(self, index: int) -> TrialConfig:
        """The :class:`TrialConfig` of trial ``index`` (built when asked: a run holds no list of them)."""
        return trial_config(self.cfg, index)


def run_experiment(cfg: Mapping[str, Any], run_dir: Path, progress: bool = True) -> dict:
    """Run ``cfg["trials"]`` trials (seeds ``cfg["seed"] + i``) into ``run_dir``; returns the summary.

    ``cfg`` is the resolved experiment config (task, perception, controller groups plus ``seed``,
    ``trials``, ``duration_s``, ``hold_s``, ``calibration`` with ``samples`` and ``hold_steps``,
    ``cloud_sampling``, ``cloud_resamples``, ``target_resamples``, ``stage_switch``, ``force_task_mismatch``: run an
    extractor trained on another task's data; ``filter``: the feature filter group, absent meaning none). Finished
    trials found in ``run_dir`` (their ``metrics.json``, and ``log.npz``, load) are kept and skipped; a trial that
    raises is recorded in ``error.txt`` and the others go on.
    Everything is checked (:func:`check_experiment`) before anything is made or written.
    The steps (:func:`open_run`, :func:`make_env`, :func:`run_one_trial`, :func:`finish_run`) are what a study
    (:mod:`dom_experiments.study`) runs too, one trial at a time on its workers.
    """
    run = open_run(cfg, run_dir)
    env = make_env(run.cfg)
    try:
        results = [run_one_trial(run.cfg, run_dir, index, run.trial(index), env, run.extractor, progress)
                   for index in tqdm(range(run.trials), desc="trials", disable=not progress)]
    finally:
        env.close()
    return finish_run(run.cfg, run_dir, results)


def trial_count(cfg: Mapping[str, Any]) -> int:
    """``cfg["trials"]``, checked: an integer in ``[1, MAX_TRIALS]`` (ValueError naming it otherwise)."""
    trials = cfg["trials"]
    require("trials", trials, is_integer(trials) and 1 <= trials <= MAX_TRIALS, f"an integer from 1 to {MAX_TRIALS:,}")
    return trials


def trial_config(cfg: Mapping[str, Any], index: int) -> TrialConfig:
    """The :class:`TrialConfig` of trial ``index`` of ``cfg`` (validated: ValueError naming a bad key)."""
    return TrialConfig.from_experiment(cfg, index)


def check_experiment(cfg: Mapping[str, Any]) -> perception.KeypointExtractor:
    """Check everything of ``cfg`` that can be checked without an env, writing nothing (:func:`check_settings`, then
    the extractor: :func:`make_extractor`); returns the extractor."""
    check_settings(cfg)
    return make_extractor(cfg)


def check_settings(cfg: Mapping[str, Any]) -> None:
    """Check the keys (:func:`~dom_experiments.config.plugin_schema.refuse_unknown_keys`), the trial count, the
    trial settings (trials differ only by their seed, so the first one's), the task's options and the controller
    (its arguments, and any checkpoint it reads:
    :meth:`~control_plugins.common.controller.Controller.prepare`); raises naming the bad value and what is
    allowed. Builds no env and writes nothing."""
    refuse_unknown_keys(cfg, ExperimentSchema, "the experiment")
    trial_count(cfg)
    trial_config(cfg, 0)
    task = cfg["task"]
    if task["env_id"] not in REGISTERED_ENVS:
        raise ValueError(f"task.env_id={task['env_id']!r} is not a registered env; dom's tasks: "
                         f"{sorted(e for e in REGISTERED_ENVS if e.startswith('DOM-'))}")
    REGISTERED_ENVS[task["env_id"]].cls.task_options_of({**task["env_kwargs"], "stage_switch": cfg["stage_switch"]})
    if cfg.get("real") is not None:
        RealEnvOptions.from_mapping(cfg["real"])
    control_plugins.make(cfg["controller"]).prepare()


def open_run(cfg: Mapping[str, Any], run_dir: Path) -> OpenedRun:
    """Check ``cfg`` (:func:`check_experiment`), then record the experiment in ``run_dir`` (made if new) or check that
    the directory holds the same one. Nothing is written before every check has passed."""
    extractor = check_experiment(cfg)
    cfg = with_reading(cfg, extractor)
    run_dir.mkdir(parents=True, exist_ok=True)
    _check_same_experiment(cfg, run_dir)
    return OpenedRun(cfg=cfg, run_dir=run_dir, trials=trial_count(cfg), extractor=extractor)


READING_KEYS = ("cloud_sampling", "cloud_resamples")
"""Experiment keys that may be null: the perception checkpoint's input contract decides them."""


def with_reading(cfg: Mapping[str, Any], extractor: perception.KeypointExtractor | None = None) -> dict:
    """``cfg`` with :data:`READING_KEYS` as the run reads the network (:func:`reading_of`: null ones from the
    checkpoint's input contract): what a run records, so that its record says what ran. ``extractor``: the
    experiment's (made, and checked, here when None and a key is null)."""
    if all(cfg.get(key) is not None for key in READING_KEYS) and extractor is None:
        return dict(cfg)
    reading = reading_of(cfg, make_extractor(cfg) if extractor is None else extractor)
    return {**cfg, "cloud_sampling": reading.sampling, "cloud_resamples": reading.resamples}


def make_extractor(cfg: Mapping[str, Any]) -> perception.KeypointExtractor:
    """The experiment's keypoint extractor, refused if it has no trained weights, (unless ``force_task_mismatch``)
    was trained on another task or (unless ``force_contract``) the experiment's cloud settings contradict how its
    inputs were made (:func:`~dom_experiments.loop.input_contract.reading_of`); logs what it was checked against."""
    extractor = perception.make(cfg["perception"])
    if extractor.untrained:
        raise ValueError(f"perception={cfg['perception']['name']} has no trained weights: pass "
                         "perception.weights=<extractor.pt> (models/perception/ holds the committed ones; "
                         "tools/train_perception.py makes more)")
    log.info(extractor.check_trained_for(cfg["task"]["name"], force=cfg["force_task_mismatch"]))
    log.info(reading_of(cfg, extractor).found)
    return extractor


def make_env(cfg: Mapping[str, Any]) -> gym.Env:
    """The experiment's env (one per process: ``physx_cpu`` holds one), made with its ``stage_switch``: the task's
    sim env, or with ``real`` (``env=real``) the real env (:func:`dom_tasks.real.env.make_real_env`)."""
    task_cfg = cfg["task"]
    if cfg.get("real") is not None:  # env=real: the arms and camera, or their dry run (dom_tasks.real)
        from dom_tasks.real.env import make_real_env

        return make_real_env(task_cfg["env_id"], task_cfg["env_kwargs"], RealEnvOptions.from_mapping(cfg["real"]),
                             cfg["stage_switch"])
    return gym.make(task_cfg["env_id"], **task_cfg["env_kwargs"], stage_switch=cfg["stage_switch"])


def trial_dir(run_dir: Path, index: int, seed: int) -> Path:
    """Where trial ``index`` (seed ``seed``) of a run keeps its files."""
    return run_dir / f"trial_{index:03d}_seed{seed}"


def crashed_result(seed: int) -> dict:
    """The result of a trial that crashed (its traceback in ``error.txt``): no metrics."""
    return {"seed": seed, "outcome": "crashed", "crashed": True, "success": False}


def finished_trial(trial: Path) -> dict | None:
    """The metrics of the finished trial in directory ``trial``, or None when it has to run (again).

    A trial is finished when its ``metrics.json`` loads with every key the tables read and, if it ran its closed
    loop, its ``log.npz`` loads. A trial whose files do not load (truncated, foreign), or that crashed, is to run
    again: its files are first moved into ``trial/set_aside_<time>/`` (nothing is lost), with a warning naming
    the file and what is wrong with it."""
    done = trial / "metrics.json"
    if done.exists():
        try:
            metrics = read_metrics(done)
            if "steps" in metrics:
                read_npz(trial / "log.npz", required=LOG_COLUMNS)
            return metrics
        except (ValueError, FileNotFoundError) as err:
            log.warning(f"{trial.name} runs again, its files set aside: {err}")
            _set_aside(trial)
    elif (trial / "error.txt").exists():
        _set_aside(trial)  # a crashed trial runs again: its record is kept
    return None


def _set_aside(trial: Path) -> Path:
    """Move the files a trial writes (:data:`TRIAL_FILES`) into a new ``trial/set_aside_<time>_<n>/``."""
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S")
    aside = next(trial / f"set_aside_{stamp}_{n}" for n in itertools.count() if not (trial / f"set_aside_{stamp}_{n}")
                 .exists())
    aside.mkdir()
    for name in TRIAL_FILES:
        if (trial / name).exists():
            (trial / name).rename(aside / name)
    return aside


def run_one_trial(cfg: Mapping[str, Any], run_dir: Path, index: int, config: TrialConfig, env: gym.Env,
                  extractor: perception.KeypointExtractor, progress: bool = True) -> dict:
    """Run trial ``index`` of an opened run (:func:`open_run`) on ``env`` (:func:`make_env` of ``cfg``) into its
    :func:`trial_dir`; returns its metrics. A finished trial is read, not rerun (:func:`finished_trial`); a trial
    that raises is recorded in ``error.txt`` (:func:`crashed_result`); a failed FEM solve is a failed trial."""
    seed = config.seed
    trial = trial_dir(run_dir, index, seed)
    finished = finished_trial(trial)
    if finished is not None:
        return finished
    trial.mkdir(exist_ok=True)
    log.info(f"trial {index} (seed {seed}): started")
    start = time.perf_counter()
    failure = None
    try:
        reader = FeatureReader.from_config(extractor, env, cfg, seed)
        trial_log = run_trial(env, reader, control_plugins.make(cfg["controller"]), config, progress)
    except FemFailure as err:  # the physics gave out: a failed trial, recorded as such
        trial_log, failure = err.log, err.message
    except Exception:  # a crash in one trial is recorded; the rest go on
        write_text(trial / "error.txt", traceback.format_exc())
        log.error(f"trial {index} (seed {seed}): crashed after {time.perf_counter() - start:.1f} s; "
                  f"traceback in {trial / 'error.txt'}")
        return crashed_result(seed)
    if trial_log is None:
        metrics = {"seed": seed, **failed_metrics(failure)}
    else:
        write_npz(trial / "log.npz", trial_log)
        metrics = {"seed": seed, **trial_metrics(trial_log, env.unwrapped.task_spec.success_threshold)}
        if failure is not None:
            metrics["failure"] = failure
        title = f"{_setup(cfg)}, seed {seed}"
        metrics["figures"] = [str(p) for p in trial_figures(trial_log, trial, title)]
    if failure is not None:
        tqdm.write(f"seed {seed}: {failure}")
    write_json(trial / "metrics.json", metrics)
    log.info(f"trial {index} (seed {seed}): {metrics['outcome']} in {time.perf_counter() - start:.1f} s"
             + (f", true error {metrics['true_steady_state_error_cm']:.2f} cm" if "steps" in metrics else "")
             + (f" ({failure})" if failure else ""))
    return metrics


def finish_run(cfg: Mapping[str, Any], run_dir: Path, results: list[dict]) -> dict:
    """Write the run's ``summary.json`` and ``summary.md`` from its trials' ``results`` (in trial order);
    returns the summary."""
    summary = {"trials": results, "summary": summarize([r for r in results if not r.get("crashed")]),
               "crashed": sum(bool(r.get("crashed")) for r in results)}
    write_json(run_dir / "summary.json", summary)
    write_text(run_dir / "summary.md", summary_table(cfg, summary))
    return summary


def rescore(run_dir: Path) -> tuple[dict, str]:
    """Recompute every finished trial's metrics of ``run_dir`` from its ``log.npz`` with the current
    :func:`trial_metrics` (after a metric's definition changed); returns the summary and its table (crashed
    trials, those with an ``error.txt``, are counted; a trial that failed before its closed loop, with no log,
    keeps its recorded metrics). Writes nothing: the run's own files stay as they were scored."""
    path = run_dir / EXPERIMENT_FILE
    if not path.is_file():
        raise FileNotFoundError(f"{run_dir} is not a run directory (no experiment.yaml)")
    cfg = yaml.safe_load(path.read_text())
    threshold = REGISTERED_ENVS[cfg["task"]["env_id"]].cls.task_spec.success_threshold
    results = []
    for trial_dir in sorted(run_dir.glob("trial_*_seed*")):
        log_path, metrics_path = trial_dir / "log.npz", trial_dir / "metrics.json"
        recorded = read_metrics(metrics_path) if metrics_path.exists() else {}
        if not log_path.exists():
            if recorded.get("outcome") == "failed":
                results.append(recorded)
            continue
        trial_log = read_npz(log_path, required=LOG_COLUMNS)
        if "perceived_success" not in trial_log:
            raise ValueError(f"{log_path} predates the paper-protocol success (no perceived_success column)")
        metrics = {"seed": int(trial_dir.name.rpartition("_seed")[2]), **trial_metrics(trial_log, threshold)}
        if "failure" in recorded:
            metrics["failure"] = recorded["failure"]
        results.append(metrics)
    crashed = sum(1 for error in run_dir.glob("trial_*_seed*/error.txt"))
    summary = {"trials": results, "summary": summarize(results), "crashed": crashed}
    return summary, summary_table(cfg, summary)


def log_differences(run_a: Path, run_b: Path) -> list[str]:
    """How two run directories' trial logs differ, bit for bit: one line per trial directory found in only one of
    them, per trial whose ``log.npz`` columns differ in name, and per column that is not exactly equal (with the
    largest difference of a numeric column); empty when every trial's log is identical. Reads only."""
    names_a = {p.name for p in Path(run_a).glob("trial_*_seed*")}
    names_b = {p.name for p in Path(run_b).glob("trial_*_seed*")}
    found = [f"{name}: only in {run_a if name in names_a else run_b}" for name in sorted(names_a ^ names_b)]
    for name in sorted(names_a & names_b):
        a, b = (read_npz(Path(run) / name / "log.npz") for run in (run_a, run_b))
        if sorted(a) != sorted(b):
            found.append(f"{name}: columns {sorted(a)} != {sorted(b)}")
            continue
        for column in sorted(a):
            if a[column].shape != b[column].shape:
                found.append(f"{name}: {column} shape {a[column].shape} != {b[column].shape}")
            elif not np.array_equal(a[column], b[column], equal_nan=a[column].dtype.kind == "f"):
                gap = (f", max |difference| {np.abs(a[column] - b[column]).max():.3g}"
                       if a[column].dtype.kind in "fiu" else "")
                found.append(f"{name}: {column} differs{gap}")
    return found


def summary_table(cfg: Mapping[str, Any], summary: dict) -> str:
    """A Markdown table of the trials and their mean +- std."""
    rows = ["| seed | steady-state error (cm) | true error (cm) | convergence (s) | success | success, paper protocol "
            "| violations |", "| --- | --- | --- | --- | --- | --- | --- |"]
    for r in summary["trials"]:
        if r.get("crashed"):
            rows.append(f"| {r['seed']} | crashed (see error.txt) | | | no | no | |")
            continue
        if r.get("outcome") == "failed" and "steps" not in r:
            rows.append(f"| {r['seed']} | failed: {r['failure']} | | | no | no | |")
            continue
        success = "failed (FEM)" if r.get("outcome") == "failed" else _yes(r["success"])
        rows.append(f"| {r['seed']} | {r['steady_state_error_cm']:.2f} | {r['true_steady_state_error_cm']:.2f} | "
                    f"{r['convergence_time_s']:.1f} | {success} | {_yes(r.get('perceived_success'))} | "
                    f"{r['bound_violations']} |")
    s = summary["summary"]
    if s:
        error, true, time = (s[k] for k in ("steady_state_error_cm", "true_steady_state_error_cm",
                                            "convergence_time_s"))
        rows.append(f"| mean +- std | {error['mean']:.2f} +- {error['std']:.2f} "
                    f"| {true['mean']:.2f} +- {true['std']:.2f} "
                    f"| {time['mean']:.1f} +- {time['std']:.1f} (n={time['n']}) "
                    f"| {100 * s['success_rate']['mean']:.0f} % | {100 * s['perceived_success_rate']['mean']:.0f} % "
                    f"| {s['bound_violations']['mean']:.1f} |")
    fem_failed = s.get("fem_failed", {}).get("count", 0) if s else 0
    head = (f"{_setup(cfg)}: {len(summary['trials'])} trials, {fem_failed} failed (FEM), "
            f"{summary['crashed']} crashed\n\n")
    foot = ("\nsuccess: ground-truth ROI error below the threshold and the task's check (Task A: marker seen); "
            "paper protocol: the perceived feature error instead of the ground truth, on at least half of the last "
            f"{STEADY_WINDOW_S:g} s. A failed trial (its FEM solve gave out; metrics.json says why) is no success "
            "and is left out of the error and time means.\n")
    if _filter_name(cfg) != "none" and "filter_lag_s" in s:
        raw, lag = s["raw_steady_state_error_cm"], s["filter_lag_s"]
        foot += (f"Feature filter: the steady-state error is of the filtered features (what the controller saw); "
                 f"of the raw ones {raw['mean']:.2f} +- {raw['std']:.2f} cm; the filter lags the raw features by "
                 f"{lag['mean']:.2f} +- {lag['std']:.2f} s (cross-correlation).\n")
    return head + "\n".join(rows) + "\n" + foot


def _setup(cfg: Mapping[str, Any]) -> str:
    """``task / preset``, or ``task / perception / controller`` (plugins) plus ``/ filter <name>`` when a feature
    filter runs."""
    if cfg.get("preset"):
        return f"{cfg['task']['name']} / {cfg['preset']}"
    filtered = _filter_name(cfg)
    return (f"{cfg['task']['name']} / {cfg['perception']['name']} / {cfg['controller']['name']}"
            + (f" / filter {filtered}" if filtered != "none" else ""))


def _filter_name(cfg: Mapping[str, Any]) -> str:
    """The feature filter of an experiment config (``"none"`` when it has no ``filter``: it predates them)."""
    return (cfg.get("filter") or {}).get("name", "none")


def _yes(flag: bool | None) -> str:
    return "yes" if flag else "no"


def check_resume(cfg: Mapping[str, Any], run_dir: Path) -> None:
    """Check that ``run_dir`` is a run directory holding the experiment ``cfg`` (the resolved config without
    ``resume``; null reading keys resolved as the run would: :func:`with_reading`); reads only.
    ``FileNotFoundError`` if it is not a run directory, ``ValueError`` naming every key that differs (recorded
    value -> asked value) if it holds another experiment."""
    path = run_dir / EXPERIMENT_FILE
    if not path.is_file():
        what = "does not exist" if not run_dir.exists() else f"has no {EXPERIMENT_FILE}"
        raise FileNotFoundError(f"resume={run_dir}: {what}, so there is no run to resume (a new run needs no "
                                "resume=; runs/ holds the run directories)")
    recorded = yaml.safe_load(path.read_text())
    if isinstance(recorded, dict) and any(recorded.get(key, "") is None for key in READING_KEYS):
        recorded = with_reading(recorded)  # a record holding nulls (runs record what they read)
    asked = yaml.safe_load(yaml.safe_dump(plain(with_reading(cfg)), sort_keys=True))
    for config in (recorded, asked):
        if isinstance(config, dict):
            for key, value in KEYS_ADDED_SINCE.items():  # a run recorded before a key existed ran at its default
                config.setdefault(key, value)
            config.pop("threads", None)  # how wide the process runs, not what it runs (results agree to round-off)
    differences = [key for key in config_differences(recorded, asked) if not _added_at_default(recorded, asked, key)]
    if differences:
        listed = "; ".join(f"{key}: {_show(recorded, key)} -> {_show(asked, key)}" for key in differences)
        raise ValueError(f"resume={run_dir} refused: it holds a different experiment ({path}); differing keys: "
                         f"{listed}. Resume with the same overrides, or start a new run.")


KEYS_ADDED_SINCE = {"filter": {"name": "none"}, "preset": None, "force_contract": False, "real": None}
"""Experiment keys added after runs were first recorded, with the value such a run ran at."""


PLUGIN_GROUPS = {"controller": control_plugins.CONTROLLERS, "perception": perception.EXTRACTORS}
"""The experiment's plugin groups and their registries (whose signatures give the configs' defaults)."""


def _added_at_default(recorded: Mapping[str, Any], asked: Mapping[str, Any], key: str) -> bool:
    """Whether ``key`` is a controller or perception argument the recording lacks (its config listed fewer before
    configs came from the plugins' signatures) asked at the plugin's default: the run ran with it."""
    group, _, argument = key.partition(".")
    if group not in PLUGIN_GROUPS or key in flat_config(recorded):
        return False
    name = asked.get(group, {}).get("name")
    try:
        default = schema_defaults(name, PLUGIN_GROUPS[group].get(name))
    except (KeyError, TypeError):
        return False
    return argument in default and flat_config(asked).get(key, _MISSING) == default[argument]


def config_differences(a: Mapping[str, Any], b: Mapping[str, Any]) -> list[str]:
    """Dotted keys whose values differ between two nested configs (a key missing on one side counts)."""
    flat_a, flat_b = flat_config(a), flat_config(b)
    return sorted(k for k in flat_a.keys() | flat_b.keys() if flat_a.get(k, _MISSING) != flat_b.get(k, _MISSING))


_MISSING = "(absent)"


def flat_config(value: Any, prefix: str = "") -> dict[str, Any]:
    """A nested config as dotted key -> value (lists and empty mappings are values)."""
    if isinstance(value, Mapping) and value:
        return {k: v for key, item in value.items() for k, v in flat_config(item, f"{prefix}{key}.").items()}
    return {prefix[:-1]: value}


def _show(cfg: Mapping[str, Any], key: str) -> str:
    return repr(flat_config(cfg).get(key, _MISSING))


def _check_same_experiment(cfg: Mapping[str, Any], run_dir: Path) -> None:
    """Record the experiment in a new run directory, or check that a resumed one holds the same (then nothing
    is written)."""
    if (run_dir / EXPERIMENT_FILE).exists():
        check_resume(cfg, run_dir)
    else:
        write_text(run_dir / EXPERIMENT_FILE, yaml.safe_dump(plain(cfg), sort_keys=True))
