"""Shared test setup: configure Vulkan before anything imports sapien; the analytic plant of the controller
tests (:mod:`dom_experiments.analysis.analytic_plant`) and its calibration (control period 0.1 s)."""

from dom_tasks.vulkan import configure_process

configure_process()  # before any test module imports sapien

import pytest  # noqa: E402

from control_plugins.common.calibration import collect_calibration  # noqa: E402
from dom_experiments.analysis.analytic_plant import DualArmStripPlant  # noqa: E402

PLANT_DT = 0.1


@pytest.fixture(scope="module")
def plant():
    return DualArmStripPlant()


@pytest.fixture(scope="module")
def calibration(plant):
    """The paper's 100 random calibration motions on the analytic plant."""
    state = {"q": plant.start}

    def step(q_dot):
        state["q"] = state["q"] + PLANT_DT * q_dot
        return state["q"], plant.features(state["q"])

    return collect_calibration(step, plant.start, plant.features(plant.start), dt=PLANT_DT)
