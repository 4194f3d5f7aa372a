"""A study's progress on the terminal: one tqdm bar over all its trials, and one line per finished cell."""

from __future__ import annotations

from typing import TYPE_CHECKING

from tqdm import tqdm

if TYPE_CHECKING:
    from dom_experiments.study.execution import StudyEvent


class StudyProgress:
    """The bar counts trials finished (kept ones included, from ``done``) of ``total``; its postfix says how many
    run now, crashed and failed (FEM) in this run; tqdm gives the rate and the ETA. :func:`run_study` feeds it the
    study's events (:meth:`event`) and finished cells (:meth:`cell`)."""

    def __init__(self, total: int, done: int, disable: bool = False):
        self.bar = tqdm(total=total, initial=done, desc="trials", unit="trial", disable=disable, smoothing=0.1)
        self.running = self.crashed = self.fem_failed = 0
        self._show()

    def event(self, event: StudyEvent) -> None:
        """Count a trial started, finished or crashed."""
        if event.kind == "started":
            self.running += 1
        else:
            self.running -= 1
            self.crashed += event.kind == "crashed"
            self.fem_failed += event.kind == "finished" and event.result.get("outcome") == "failed"
            self.bar.update(1)
            if event.kind == "crashed":
                self.bar.write(f"{event.job.cell.name} seed {event.job.seed} crashed: "
                               f"{(event.error or '').strip().splitlines()[-1:]}")
        self._show()

    def cell(self, name: str, summary: dict) -> None:
        """The line of a cell whose trials are all in."""
        s, trials = summary["summary"], summary["trials"]
        ran = len(trials) - summary["crashed"]
        if s:
            error, true = s["steady_state_error_cm"], s["true_steady_state_error_cm"]
            numbers = (f"success {round(s['success_rate']['mean'] * ran)}/{ran} (paper protocol "
                       f"{round(s['perceived_success_rate']['mean'] * ran)}/{ran}), error {error['mean']:.2f} +- "
                       f"{error['std']:.2f} cm (true {true['mean']:.2f} +- {true['std']:.2f})")
        else:
            numbers = "no trial ran"
        self.bar.write(f"cell {name}: {len(trials)} trials, {numbers}, crashed {summary['crashed']}")

    def close(self) -> None:
        self.bar.close()

    def _show(self) -> None:
        self.bar.set_postfix_str(f"running {self.running}, crashed {self.crashed}, FEM failed {self.fem_failed}")
