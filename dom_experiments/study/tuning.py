"""A tuning study's protocol: every method's search space, of one size for all, and the rule that picks from it.

``study.tune`` (:class:`TuneSpec`) declares, per method, ``configurations`` candidate configurations, each a list
of Hydra experiment overrides (``[controller=gmlc, controller.window_time=4.0]``), and the rule, declared before
anything runs. The study runs every configuration on the same seeds of each task, as ordinary cells (a cell per
task x method x configuration, named ``<task>_<method>-c<index>``: :attr:`Candidate.label`); then :func:`choose`
picks, per task and method, the configuration the rule ranks first
(:mod:`~dom_experiments.study.tuning_record` writes the choice beside the table).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from dom_tasks.common.checks import require, require_integer

METHOD_AXIS = "method"
"""The axis a tuning study adds after its own (one value per configuration, :attr:`Candidate.label`), and the axis
of an evaluation study whose values are tuned methods (:mod:`~dom_experiments.study.tuned`)."""
RULES = ("success_then_error",)
"""The rules :func:`choose` knows. ``success_then_error``: the most ground-truth successes over the study's seeds
(a crashed, failed or pending trial is none), then the lowest mean true steady-state error (cm; a configuration
with no finished trial ranks last); ties go to the configuration listed first."""


@dataclass(frozen=True)
class Candidate:
    """One configuration of one method.

    Attributes:
        method: the method's name (``ppc``); ``index``: its place in the method's list, from 0.
        overrides: Hydra experiment overrides of the configuration, applied after the study's own.
    """

    method: str
    index: int
    overrides: tuple[str, ...]

    @property
    def label(self) -> str:
        """Its value of the ``method`` axis, hence its cell's name after the task: ``ppc-c3``."""
        return f"{self.method}-c{self.index}"


@dataclass(frozen=True)
class TuneSpec:
    """What a tuning study searches (``study.tune``).

    Attributes:
        configurations: configurations per method (>= 1): every method declares exactly this many.
        methods: (method name, its configurations) pairs, in the order the record lists them; each configuration
            a non-empty tuple of ``key=value`` overrides, none repeated within a method.
        rule: how the choice is made, one of :data:`RULES`.
    """

    configurations: int
    methods: tuple[tuple[str, tuple[tuple[str, ...], ...]], ...]
    rule: str = "success_then_error"

    def __post_init__(self):
        require_integer("study.tune.configurations", self.configurations, 1)
        require("study.tune.rule", self.rule, self.rule in RULES, f"one of {list(RULES)}")
        if not self.methods:
            raise ValueError("study.tune.methods is empty: give each method its configurations, e.g. "
                             "ppc: [[controller=ppc], [controller=ppc, controller.damping=0.05]]")
        names = [name for name, _ in self.methods]
        require("study.tune.methods", names, len(set(names)) == len(names), "methods named once each")
        for name, configurations in self.methods:
            where = f"study.tune.methods.{name}"
            require(f"{where} (the method's name)", name, isinstance(name, str)
                    and re.fullmatch(r"[A-Za-z0-9_.]+", name) is not None, "letters, digits, '_' or '.'")
            if len(configurations) != self.configurations:
                raise ValueError(f"{where} declares {len(configurations)} configurations, not "
                                 f"study.tune.configurations={self.configurations}: every method gets the same "
                                 "budget")
            for index, overrides in enumerate(configurations):
                require(f"{where}[{index}]", list(overrides), bool(overrides) and all(
                    isinstance(o, str) and "=" in o for o in overrides), "a non-empty list of key=value overrides")
                if overrides in configurations[:index]:
                    raise ValueError(f"{where}[{index}] repeats configuration {configurations.index(overrides)} "
                                     f"({list(overrides)}): a repeat spends the budget on nothing")

    @classmethod
    def from_mapping(cls, cfg: Mapping[str, Any]) -> TuneSpec:
        """From a resolved ``study.tune`` node: ``configurations``, ``rule``, ``methods`` (name -> list of lists of
        overrides)."""
        require("study.tune", cfg, isinstance(cfg, Mapping), "a mapping of configurations, rule and methods")
        unknown = sorted(set(cfg) - {"configurations", "rule", "methods"})
        require("study.tune", unknown, not unknown, "configurations, rule and methods only")
        methods = cfg.get("methods") or {}
        require("study.tune.methods", methods, isinstance(methods, Mapping), "a mapping of method -> configurations")
        parsed = []
        for name, configurations in methods.items():
            require(f"study.tune.methods.{name}", configurations, isinstance(configurations, Sequence) and not
                    isinstance(configurations, str) and all(isinstance(c, Sequence) and not isinstance(c, str)
                                                            for c in configurations),
                    "a list of configurations, each a list of overrides")
            parsed.append((str(name), tuple(tuple(str(o) for o in c) for c in configurations)))
        return cls(configurations=cfg.get("configurations"), methods=tuple(parsed),
                   rule=cfg.get("rule", cls.rule))

    def candidates(self) -> list[Candidate]:
        """Every configuration of every method, method by method (the order of the cells after the task)."""
        return [Candidate(method=name, index=index, overrides=overrides)
                for name, configurations in self.methods for index, overrides in enumerate(configurations)]

    def record(self) -> dict:
        """As plain data (in ``study.yaml``)."""
        return {"configurations": self.configurations, "rule": self.rule,
                "methods": {name: [list(c) for c in configurations] for name, configurations in self.methods}}


@dataclass(frozen=True)
class Evaluated:
    """A configuration's results on one task (the numbers of its table row).

    Attributes:
        candidate: the configuration.
        cell: its cell's directory name; ``trials``: the study's seeds; ``ran``: trials that ran (neither
            crashed nor pending); ``pending``: not run yet; ``crashed``: crashed.
        successes: ground-truth successes (of ``trials``: a crashed or pending trial is none).
        true_error_cm: mean true steady-state error over the trials that finished, cm (NaN where none did).
    """

    candidate: Candidate
    cell: str
    trials: int
    ran: int
    pending: int
    crashed: int
    successes: int
    true_error_cm: float


def choose(evaluated: Sequence[Evaluated], rule: str) -> int:
    """The index in ``evaluated`` (one method's configurations on one task, in their order) of the one ``rule``
    ranks first (:data:`RULES`); ties go to the first."""
    require("rule", rule, rule in RULES, f"one of {list(RULES)}")
    require("evaluated", list(evaluated), bool(evaluated), "at least one configuration's results")

    def rank(i: int) -> tuple[int, float]:
        error = evaluated[i].true_error_cm
        return -evaluated[i].successes, error if math.isfinite(error) else math.inf

    return min(range(len(evaluated)), key=rank)
