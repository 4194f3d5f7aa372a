"""Shared test setup: configure Vulkan (``import dom_tasks``) before anything imports sapien; the analytic
plant of the controller tests and its calibration (control period 0.1 s)."""

import pytest

import dom_tasks  # noqa: F401
from control_plugins.analytic_plant import DualArmStripPlant
from control_plugins.calibration import collect_calibration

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
