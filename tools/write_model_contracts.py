"""Write each committed model's input contract into its file, from ``models/perception/manifest.json``.

    python tools/write_model_contracts.py           # rewrite every file whose contract is not the manifest's
    python tools/write_model_contracts.py --check   # only say which files disagree (exit status 1 if any)

For each task file of each manifest model: the file must hold the manifest's family, record the manifest's task
(if it records one) and have an encoder of the manifest's size
(:func:`dom_experiments.loop.input_contract.encoder_size`); then it is written again
(:meth:`LearnedExtractor.save <perception.common.learned.LearnedExtractor.save>`, a
``dom.learned_extractor.v2`` file) with the manifest's contract, beside it first, and replaces it only once the new
file has been read back with the same config, dataset hash and weights, bit for bit (else both are left, the new
one as ``<file>.new``). A file that already records
the manifest's contract is left as it is. Anything else is refused naming the file, before it is touched.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

from dom_experiments.loop.input_contract import encoder_size
from perception.common.input_contract import InputContract
from perception.common.learned import LearnedExtractor
from perception.common.model_manifest import MANIFEST, load_manifest


def same_tensors(first: dict[str, torch.Tensor], second: dict[str, torch.Tensor]) -> bool:
    """Whether two state dicts hold the same names, dtypes, shapes and bytes."""
    return first.keys() == second.keys() and all(
        a.dtype == b.dtype and a.shape == b.shape
        and torch.equal(a.reshape(-1).contiguous().view(torch.uint8), b.reshape(-1).contiguous().view(torch.uint8))
        for a, b in ((first[k], second[k]) for k in first))


def write_contract(path: Path, task: str, contract: InputContract, check_only: bool) -> str:
    """Bring ``path``'s contract to ``contract`` (of ``task``); returns what was done. ``ValueError`` naming the
    file where it is not the manifest's model."""
    extractor = LearnedExtractor.load(path)
    if extractor.plugin_name != contract.family:
        raise ValueError(f"{path}: holds a {extractor.plugin_name} network, the manifest says {contract.family}")
    if extractor.trained_on not in (None, task):
        raise ValueError(f"{path}: records task {extractor.trained_on}, the manifest says {task}")
    if encoder_size(extractor) != contract.size:
        raise ValueError(f"{path}: its encoder is of size {encoder_size(extractor)}, the manifest says {contract.size}")
    if extractor.contract == contract:
        return f"{path}: records the manifest's contract"
    if check_only:
        return f"{path}: records {extractor.contract}, the manifest says {contract}"
    before = torch.load(path, map_location="cpu", weights_only=True)
    written = path.with_name(path.name + ".new")
    extractor.save(written, contract=contract)
    after = torch.load(written, map_location="cpu", weights_only=True)
    if not (same_tensors(before["state_dict"], after["state_dict"]) and before["config"] == after["config"]
            and before.get("dataset_hash") == after["dataset_hash"]
            and LearnedExtractor.load(written).contract == contract):
        raise RuntimeError(f"{path}: the rewritten file {written} does not read back as the same model; both left "
                           "as they are")
    written.replace(path)
    return f"{path}: contract written ({contract.sampling}, {contract.points} points, {contract.resamples} input(s))"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report the files that disagree")
    args = parser.parse_args()
    reports = []
    for name, model in load_manifest(MANIFEST).items():
        for task, file in model.files.items():
            reports.append(write_contract(file.path, task, model.contract(task), args.check))
            print(f"{name}: {reports[-1]}")
    if args.check and any("the manifest says" in report for report in reports):
        sys.exit(1)


if __name__ == "__main__":
    main()
