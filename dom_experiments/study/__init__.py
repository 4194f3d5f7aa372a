"""Studies: a grid of experiments (tasks x controllers x perceptions x ... x seeds) run as Ray tasks, aggregated
into the paper's Table III (``python tools/study.py study=<name>``, ``configs/study/``).

* :mod:`~dom_experiments.study.grid`: the grid (:class:`StudySpec`, its cells, ``study.yaml``);
* :mod:`~dom_experiments.study.execution`: the trials on Ray workers (:func:`run_study`), through the runner's own
  per-trial function: a study directory holds one run directory per cell, as ``tools/run.py`` writes them;
* :mod:`~dom_experiments.study.progress`: the progress bar and the per-cell lines;
* :mod:`~dom_experiments.study.aggregate`: the table (``table.md``, ``.csv``, ``.json``), with
  :mod:`~dom_experiments.study.paper`'s real-robot numbers beside, and :mod:`~dom_experiments.study.figure`;
* tuning (issue 37): :mod:`~dom_experiments.study.tuning` (every method's configurations, one budget, and the
  rule), :mod:`~dom_experiments.study.tuning_record` (the choice: ``tuning.json``, ``tuning.md``) and
  :mod:`~dom_experiments.study.tuned` (an evaluation study running the choice, ``study.tuned=<dir>``).
"""

from dom_experiments.study.aggregate import TableRow, table_rows, write_tables
from dom_experiments.study.execution import ExecutionOptions, StudyEvent, StudyRun, run_study
from dom_experiments.study.grid import Cell, StudySpec, check_same_study, read_study

__all__ = ["Cell", "ExecutionOptions", "StudyEvent", "StudyRun", "StudySpec", "TableRow", "check_same_study",
           "read_study", "run_study", "table_rows", "write_tables"]
