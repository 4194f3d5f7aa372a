"""The experiment runner: task + perception + controller composed from configs, run over seeds.

Data flows one way: env -> observation -> perception (:class:`FeatureReader`) -> features -> controller ->
joint velocities -> env. :func:`run_experiment` is what ``tools/run.py`` calls.
"""

from dom_experiments.loop.features import FeatureReader
from dom_experiments.loop.runner import run_experiment

__all__ = ["FeatureReader", "run_experiment"]
