"""control_plugins: controllers as plugins (see :class:`control_plugins.controller.Controller`)."""

from control_plugins import gdoom, gmlc, hold, pinv_p, ppc, rl  # noqa: F401  (registers the built-in plugins)
from control_plugins.controller import NUM_JOINTS, Controller, ControlObservation
from control_plugins.registry import CONTROLLERS, available, make, register

__all__ = ["CONTROLLERS", "NUM_JOINTS", "ControlObservation", "Controller", "available", "make", "register"]
