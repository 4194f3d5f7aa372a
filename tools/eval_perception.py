"""Compare trained keypoint extractors on a task's held-out sequences against the ground-truth material points.

    python tools/eval_perception.py --data data/slit_open/eval.npz \\
        --extractor keygrid=runs/train/.../extractor.pt --extractor pointnet2=runs/train/.../extractor.pt ...

Each ``--extractor`` is ``LABEL=CHECKPOINT`` (a :meth:`LearnedExtractor.save` file; the plugin is read from it) or
``LABEL=config:CONFIG`` (a ``configs/perception/`` option without weights: a learned one at its initial weights,
e.g. ``config:keygrid_fast``, or a learning-free one such as ``config:fpfh``). Writes ``table.md``,
``results.json`` and ``keypoints.png`` (the paper's Fig. 6) into a new directory under ``--out`` and prints the
table. Latency is the median wall ms per 2048-point cloud on
``--device`` (default the CPU, with ``--threads`` torch threads).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

import perception
from dom_experiments.config import perception_config
from perception.common.comparison import compare, keypoint_figure, report_table
from perception.common.dataset import CloudDataset, file_hash
from perception.common.learned import LearnedExtractor


def load_extractor(spec: str, device: str):
    label, sep, source = spec.partition("=")
    if not sep or not label:
        raise SystemExit(f"--extractor needs LABEL=CHECKPOINT or LABEL=config:CONFIG, got {spec!r}")
    if source.startswith("config:"):
        try:
            config = perception_config(source.removeprefix("config:"))
        except ValueError as error:
            raise SystemExit(f"--extractor {label}: {error}") from None
        learned = {"weights": None, "device": device}  # only for the options a plugin has
        return label, perception.make({**config, **{k: v for k, v in learned.items() if k in config}})
    if not Path(source).is_file():
        raise SystemExit(f"--extractor {label}: no checkpoint at {source}")
    return label, LearnedExtractor.load(source, device=device)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", required=True, help="evaluation set .npz (tools/collect.py: data/<task>/eval.npz)")
    parser.add_argument("--extractor", action="append", required=True, metavar="LABEL=CHECKPOINT|LABEL=config:CONFIG")
    parser.add_argument("--out", default="runs/eval_perception", help="parent of the new result directory")
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads")
    parser.add_argument("--device", default="cpu", help="where the networks run (cpu, cuda)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    dataset = CloudDataset.load(args.data)
    extractors = dict(load_extractor(spec, args.device) for spec in args.extractor)
    for label, extractor in extractors.items():
        trained_on = getattr(extractor, "dataset_hash", None)
        origin = (f"trained on dataset {trained_on}" if trained_on else "untrained" if extractor.untrained
                  else "learning-free")
        print(f"{label}: {type(extractor).__name__}, {origin}")
    out = Path(args.out) / f"{time.strftime('%Y-%m-%d_%H-%M-%S')}_{Path(args.data).parent.name}_{Path(args.data).stem}"
    out.mkdir(parents=True, exist_ok=False)
    rows = compare(extractors, dataset)
    table = report_table(rows)
    (out / "table.md").write_text(table)
    (out / "results.json").write_text(json.dumps({"data": args.data, "data_hash": file_hash(args.data),
                                                  "threads": args.threads, "device": args.device,
                                                  "rows": rows}, indent=2))
    figure = keypoint_figure(extractors, dataset, out / "keypoints.png")
    print(table)
    print(f"wrote {out / 'table.md'}, {out / 'results.json'}, {figure}")


if __name__ == "__main__":
    main()
