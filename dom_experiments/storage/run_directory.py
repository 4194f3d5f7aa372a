"""A launch's output directory: checked before anything is written, locked while a launch uses it, and left as it
was found when the launch is refused.

Every tool that writes a directory (``tools/run.py``, ``study.py``, ``collect.py``, ``train_perception.py``,
``train_rl.py``) names :class:`OutputDirectoryGuard` in its Hydra config (``hydra.callbacks.output_directory``).
Before Hydra makes the directory or writes its launch record (``.hydra/``, the log) into it, the guard

1. refuses a config whose chosen options or ``name`` keys would become paths outside dom's folders
   (``task.name=../../x``, ``controller=../../x``): each must be a plain name (:data:`SAFE_NAME`);
2. refuses a directory that exists, is not empty and holds nothing of the tool's (none of its ``markers``):
   ``hydra.run.dir=.`` in a checkout, or a folder of the user's, is refused naming what is in it, so no file of
   the user's can be overwritten;
3. refuses a directory of the tool's own when the tool continues runs only through ``resume=`` and none was given,
   and a ``resume=`` of a directory holding nothing of the tool's;
4. makes the directory and its missing parents, remembering which it made, and locks it (``filelock``: an OS lock
   that dies with the process), recording the holder (pid, host, user, command, start) in ``.dom.lock.json``: a
   second launch on a directory in use is refused naming the holder.

The tool's task function runs inside :func:`launch`. If it raises before the tool recorded its run (a marker
that was not there before appeared), what this launch wrote is removed: Hydra's launch record and log (those
that were not there before), the lock files, and the directories the guard made, when they are then empty.
Nothing that was there before, and nothing else, is ever removed.
"""

from __future__ import annotations

import getpass
import json
import os
import re
import socket
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from filelock import FileLock, Timeout
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from dom_experiments.storage.files import write_json

LOCK = ".dom.lock"
"""The lock file of a directory in use (``filelock``)."""
HOLDER = ".dom.lock.json"
"""Who holds the lock: pid, host, user, command, start time (written once the lock is held)."""
SAFE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.+-]*")
"""What a config option or ``name`` that becomes part of a path may look like (no ``/``, no leading ``.``)."""
HYDRA_RECORD = ("config.yaml", "hydra.yaml", "overrides.yaml")
"""The files Hydra writes into ``hydra.output_subdir``."""


class LaunchRefused(SystemExit):
    """A launch refused before anything was written: exits with the message (no traceback)."""


@dataclass
class Claim:
    """A directory a launch holds.

    Attributes:
        path: the directory, absolute.
        tool: the tool's name, for messages.
        markers: glob patterns (relative to ``path``) of the files that say the tool recorded a run there.
        made: the directories this launch made, outermost first (``path`` last, when it was new).
        launch_files: the files Hydra writes for this launch (its record, its log) that were not there before.
        launch_folders: the folders Hydra makes for them (``.hydra/``) that were not there before.
        marked_before: whether a marker existed when the launch started.
        lock_made: whether the lock file is this launch's (it stays after a kept run, for the next launch).
        lock: the held lock (None once released).
    """

    path: Path
    tool: str
    markers: tuple[str, ...]
    made: list[Path] = field(default_factory=list)
    launch_files: list[Path] = field(default_factory=list)
    launch_folders: list[Path] = field(default_factory=list)
    marked_before: bool = False
    lock_made: bool = False
    lock: FileLock | None = None

    def recorded(self) -> bool:
        """Whether the tool has recorded a run in the directory (a marker exists now, or did before)."""
        return self.marked_before or has_marker(self.path, self.markers)

    def release(self) -> None:
        """Drop the holder record and the lock (idempotent)."""
        if self.lock is not None:
            (self.path / HOLDER).unlink(missing_ok=True)
            self.lock.release()
            self.lock = None

    def undo(self) -> list[Path]:
        """Remove what this launch wrote (its Hydra record and log, the lock files) and the directories it made
        that are then empty, innermost first; returns what was removed. Nothing else is touched."""
        self.release()
        removed = []
        for file in self.launch_files + ([self.path / LOCK] if self.lock_made else []):
            if file.is_file():
                file.unlink()
                removed.append(file)
        for folder in self.launch_folders[::-1] + self.made[::-1]:
            if _remove_if_empty(folder):
                removed.append(folder)
        return removed


_claims: dict[str, Claim] = {}


class OutputDirectoryGuard(Callback):
    """Hydra callback that claims a tool's output directory before Hydra writes into it (see the module).

    Args:
        tool: the tool, for messages (``"tools/run.py"``).
        markers: glob patterns (relative to the directory) of what the tool writes once a run is under way
            (``["experiment.yaml"]``): a directory holding one is the tool's own.
        resume_key: the config key that names a directory to continue (``"resume"``): a directory of the tool's
            own is then refused without it. ``None``: the tool continues in its own directory when pointed at it
            again (``tools/collect.py``, ``tools/train_perception.py``).
    """

    def __init__(self, tool: str, markers: Sequence[str], resume_key: str | None = "resume"):
        self.tool = tool
        self.markers = tuple(markers)
        self.resume_key = resume_key

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        """Check the names and the directory, make it and lock it, before Hydra writes anything."""
        self._claim(config, str(OmegaConf.select(config, "hydra.run.dir")), new_ok=True)

    def on_job_start(self, config: DictConfig, **kwargs: Any) -> None:
        """A multirun's job (``-m``): its directory is made by Hydra's launcher just before, so it is claimed here;
        a directory the launcher made is never removed."""
        path = os.path.abspath(str(config.hydra.runtime.output_dir))
        if path not in _claims:
            self._claim(config, path, new_ok=False)

    def _claim(self, config: DictConfig, directory: str, new_ok: bool) -> None:
        refuse = _refuser(self.tool)
        check_names(config, refuse)
        path = Path(os.path.abspath(directory))
        resuming = bool(self.resume_key and OmegaConf.select(config, self.resume_key, default=None))
        claim = Claim(path=path, tool=self.tool, markers=self.markers)
        if path.exists():
            _check_existing(path, self.markers, self.resume_key, resuming, refuse)
            claim.marked_before = has_marker(path, self.markers)
        elif resuming:
            refuse(f"{self.resume_key}={path}: the directory does not exist, so there is nothing to resume")
        elif new_ok:
            claim.made = _make_directories(path)
        claim.launch_files = [f for f in _hydra_launch_files(config, path) if not f.exists()]
        claim.launch_folders = sorted({folder for f in claim.launch_files for folder in f.parents
                                       if path in folder.parents and not folder.exists()}, key=lambda p: len(p.parts))
        claim.lock_made = not (path / LOCK).exists()
        claim.lock = _lock(path, self.tool, refuse)
        _claims[str(path)] = claim


def check_names(config: DictConfig, refuse) -> None:
    """Refuse chosen config options (``hydra.runtime.choices``, Hydra's own aside) and group ``name`` keys that are
    not plain names: they become parts of paths (config files, run directories)."""
    choices = OmegaConf.select(config, "hydra.runtime.choices", default=None) or {}
    asked = {f"{group}": option for group, option in choices.items() if not group.startswith("hydra/")}
    for key, value in config.items_ex(resolve=False):
        if key != "hydra" and isinstance(value, DictConfig) and "name" in value:
            asked[f"{key}.name"] = OmegaConf.select(config, f"{key}.name", throw_on_resolution_failure=False)
    for key, value in asked.items():
        if value is not None and not (isinstance(value, str) and SAFE_NAME.fullmatch(value) and ".." not in value):
            refuse(f"{key}={value!r} is not a plain name (letters, digits, '_', '-', '.', '+', no '/' and no '..'): "
                   "it would become a path outside dom's folders")


def has_marker(path: Path, markers: Sequence[str]) -> bool:
    """Whether ``path`` holds a file matching one of the glob patterns ``markers``."""
    return any(next(path.glob(marker), None) is not None for marker in markers)


@contextmanager
def launch(run_dir: Path | str) -> Iterator[Claim | None]:
    """Run a tool's work on its claimed ``run_dir``: on any exception (Ctrl-C and ``sys.exit`` included) before the
    tool recorded a run there, undo what the launch wrote (:meth:`Claim.undo`); release the lock at the end. A
    directory no guard claimed (a tool called from Python) is yielded as ``None`` and left alone."""
    claim = _claims.pop(os.path.abspath(str(run_dir)), None)
    try:
        yield claim
    except BaseException:
        if claim is not None and not claim.recorded():
            claim.undo()
        raise
    finally:
        if claim is not None:
            claim.release()


def holder(path: Path) -> str:
    """Who holds the lock of ``path``, from its holder record, for messages."""
    try:
        record = json.loads((path / HOLDER).read_text())
        return (f"pid {record['pid']} on {record['host']} (user {record['user']}, since {record['started']}): "
                f"{' '.join(record['command'])}")
    except (OSError, ValueError, KeyError, TypeError):
        return "another process (its holder record is not readable yet)"


def _refuser(tool: str):
    def refuse(message: str):
        raise LaunchRefused(f"{tool}: {message}")
    return refuse


def _check_existing(path: Path, markers: tuple[str, ...], resume_key: str | None, resuming: bool, refuse) -> None:
    if not path.is_dir():
        refuse(f"{path} exists and is not a directory; choose another hydra.run.dir")
    owned = has_marker(path, markers)
    if resuming and not owned:
        refuse(f"{resume_key}={path} holds nothing of a run ({' or '.join(markers)}), so there is nothing to resume")
    if owned and resume_key and not resuming:
        refuse(f"{path} holds a run already; {resume_key}={path} continues it, or leave hydra.run.dir out for a new "
               "directory")
    entries = sorted(p.name for p in path.iterdir())
    if entries and not owned:
        shown = ", ".join(entries[:5]) + (f" and {len(entries) - 5} more" if len(entries) > 5 else "")
        refuse(f"{path} is not empty ({shown}) and holds nothing of this tool's ({' or '.join(markers)}): dom writes "
               "only into a new or empty directory, or one of its own, so that nothing there can be overwritten; "
               "choose another hydra.run.dir")


def _make_directories(path: Path) -> list[Path]:
    """Make ``path`` and its missing parents; returns those made, outermost first."""
    missing = [p for p in [path, *path.parents] if not p.exists()][::-1]
    path.mkdir(parents=True, exist_ok=True)
    return missing


def _hydra_launch_files(config: DictConfig, path: Path) -> list[Path]:
    """The files Hydra will write for this launch: its record in ``hydra.output_subdir`` and the job's log."""
    files = []
    subdir = OmegaConf.select(config, "hydra.output_subdir", default=None)
    if subdir is not None:
        files += [path / str(subdir) / name for name in HYDRA_RECORD]
    job = OmegaConf.select(config, "hydra.job.name", default=None)
    if job is not None and OmegaConf.select(config, "hydra.job_logging.handlers.file", default=None) is not None:
        files.append(path / f"{job}.log")
    return files


def _lock(path: Path, tool: str, refuse) -> FileLock:
    """Lock ``path`` (refused, naming the holder, if another process holds it) and record the holder."""
    lock = FileLock(path / LOCK, timeout=0)
    try:
        lock.acquire()
    except Timeout:  # the directory existed (its holder made it): nothing of this launch to undo
        refuse(f"{path} is in use by {holder(path)}; wait for it to finish (or stop it), then launch again")
    write_json(path / HOLDER, {"pid": os.getpid(), "host": socket.gethostname(), "user": _user(), "tool": tool,
                               "command": [sys.executable, *sys.argv], "started": time.strftime("%Y-%m-%d %H:%M:%S")})
    return lock


def _user() -> str:
    try:
        return getpass.getuser()
    except (KeyError, OSError):
        return str(os.getuid())


def _remove_if_empty(folder: Path) -> bool:
    try:
        folder.rmdir()
        return True
    except OSError:  # not empty (or gone): leave it
        return False
