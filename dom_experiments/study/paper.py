"""The paper's Table III (sec. IV): real-robot results, 20 trials per task and method, Key-Grid perception.

From ``paper.tex`` (shared/reference): the method ("Ours", PPC), GMLC (the paper's "GLMC", Yu et al. T-RO) and
G-DOOM (Ma et al. ICRA 2022) on Tasks A (slit_open), B (square_grab), C (letter_shape). The paper does not say
how its success is judged beyond "success rate"; dom's ground-truth and perceived ("paper protocol") successes
are both shown beside it.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class PaperResult:
    """One task and method of Table III.

    Attributes:
        error_cm, error_std_cm: steady-state error, cm (mean, std over 20 trials).
        time_s, time_std_s: convergence time, s.
        success_rate: fraction of the 20 trials that succeeded.
    """

    error_cm: float
    error_std_cm: float
    time_s: float
    time_std_s: float
    success_rate: float


PAPER_TRIALS = 20
"""Real-robot trials per task and method in Table III."""
METHOD_NAMES = {"ppc": "PPC (ours)", "gmlc": "GMLC", "gdoom": "G-DOOM"}
"""dom's controller plugin -> the paper's name for the method."""
TABLE3: dict[tuple[str, str], PaperResult] = {
    ("slit_open", "ppc"): PaperResult(1.3, 0.4, 22, 4, 1.00),
    ("slit_open", "gmlc"): PaperResult(1.7, 0.3, 28, 6, 0.95),
    ("slit_open", "gdoom"): PaperResult(1.8, 0.4, 30, 5, 0.90),
    ("square_grab", "ppc"): PaperResult(1.9, 0.4, 65, 4, 0.85),
    ("square_grab", "gmlc"): PaperResult(2.3, 0.4, 76, 4, 0.75),
    ("square_grab", "gdoom"): PaperResult(2.2, 0.2, 79, 5, 0.70),
    ("letter_shape", "ppc"): PaperResult(1.5, 0.3, 64, 4, 0.85),
    ("letter_shape", "gmlc"): PaperResult(2.1, 0.4, 75, 5, 0.70),
    ("letter_shape", "gdoom"): PaperResult(2.5, 0.4, 77, 6, 0.55),
}
"""(task config, controller plugin) -> the paper's real-robot result."""


def paper_result(task: str | None, controller: str | None) -> PaperResult | None:
    """Table III's entry for a task and the controller plugin a cell ran (its ``controller.name``: a preset or
    other constants of the paper's method, e.g. ``experiment=keygrid``, get the method's entry), None if the paper
    has none."""
    return TABLE3.get((task, controller))
