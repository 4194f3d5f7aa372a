"""Convert an old, pickled RL checkpoint once: ``python tools/convert_rl_checkpoint.py DIR --trust-pickle``.

The old format (SB3's ``model.zip``, a pickled ``vecnormalize.pkl`` and, for SAC, ``replay_buffer.pkl``) is read
by unpickling, which runs whatever code the files name: dom no longer reads it. This tool reads it once, with SB3,
and writes the safe format of :mod:`control_plugins.rl.checkpoint` into the same directory (``policy.pt``,
``normalization.npz``, ``replay_buffer.npz`` when the old one had a replay buffer, and a new ``policy.json``; the
old ``policy.json`` is kept as ``policy.v0.json``). It never overwrites a file: if any of these exists it stops
before writing. It refuses to run without ``--trust-pickle``: pass it only for files you made or otherwise trust.
The old files stay; delete them once the converted checkpoint works.
"""

from __future__ import annotations

import argparse
import json
import pickle
import shutil
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

from control_plugins.rl import checkpoint as rl_checkpoint
from control_plugins.rl.checkpoint import ALGORITHMS, PolicyMetadata, save_checkpoint

OLD_MODEL, OLD_NORMALIZATION, OLD_REPLAY_BUFFER = rl_checkpoint.OLD_FILES
OLD_METADATA = "policy.v0.json"
"""What the old ``policy.json`` is renamed to."""


@dataclass(frozen=True)
class Conversion:
    """What :func:`convert` wrote into ``directory``: the new files' names, ``kept`` the old metadata's new name."""

    directory: Path
    written: list[str]
    kept: str


def convert(directory: str | Path, trust_pickle: bool = False) -> Conversion:
    """Convert the old-format checkpoint in ``directory`` (see the module). ``PermissionError`` without
    ``trust_pickle``; ``FileNotFoundError`` if the old files are not there; ``FileExistsError`` (before writing
    anything) if a file it would write exists."""
    directory = Path(directory)
    if not trust_pickle:
        raise PermissionError("converting unpickles model.zip and vecnormalize.pkl, which runs any code they name: "
                              "pass --trust-pickle only for files you made or otherwise trust")
    missing = [name for name in (OLD_MODEL, OLD_NORMALIZATION, rl_checkpoint.METADATA)
               if not (directory / name).is_file()]
    if missing:
        raise FileNotFoundError(f"{directory} is not an old-format RL checkpoint (missing {', '.join(missing)})")
    replay = (directory / OLD_REPLAY_BUFFER).is_file()
    targets = [rl_checkpoint.WEIGHTS, rl_checkpoint.NORMALIZATION, OLD_METADATA] + \
        ([rl_checkpoint.REPLAY_BUFFER] if replay else [])
    existing = [name for name in targets if (directory / name).exists()]
    if existing:
        raise FileExistsError(f"{directory} already holds {', '.join(existing)}: nothing written (this tool never "
                              "overwrites; move them away to convert again)")
    old = json.loads((directory / rl_checkpoint.METADATA).read_text())
    if "format" in old:
        raise FileExistsError(f"{directory / rl_checkpoint.METADATA} is already new-format metadata: nothing written")
    model = ALGORITHMS[old["algo"]].load(directory / OLD_MODEL, device="cpu")
    with open(directory / OLD_NORMALIZATION, "rb") as file:
        normalization = pickle.load(file)  # trusted by the caller: a VecNormalize without its venv
    if replay:
        model.load_replay_buffer(directory / OLD_REPLAY_BUFFER)
    metadata = PolicyMetadata(**old, action_size=int(model.action_space.shape[0])) if "action_size" not in old \
        else PolicyMetadata(**old)
    with tempfile.TemporaryDirectory(dir=directory, prefix=".convert_") as scratch:
        save_checkpoint(scratch, model, normalization, metadata, replay_buffer=replay)
        rl_checkpoint.read_record(scratch)  # what was written loads
        (directory / rl_checkpoint.METADATA).rename(directory / OLD_METADATA)
        written = [rl_checkpoint.METADATA, *(name for name in targets if name != OLD_METADATA)]
        for name in written:
            shutil.move(Path(scratch) / name, directory / name)
    return Conversion(directory, written, OLD_METADATA)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("directory", help="an old-format checkpoint directory (model.zip, vecnormalize.pkl, "
                                          "policy.json)")
    parser.add_argument("--trust-pickle", action="store_true",
                        help="required: the old files are unpickled, which runs any code they name")
    args = parser.parse_args(argv)
    try:
        done = convert(args.directory, args.trust_pickle)
    except (PermissionError, FileNotFoundError, FileExistsError) as err:
        print(f"convert_rl_checkpoint: {err}", file=sys.stderr)
        return 2
    print(f"{done.directory}: wrote {', '.join(done.written)} (the old policy.json is now {done.kept}); the old "
          f"{OLD_MODEL} and {OLD_NORMALIZATION} are no longer read: delete them once the checkpoint works")
    return 0


if __name__ == "__main__":
    sys.exit(main())
