"""control_plugins: controllers as plugins, one subpackage each, over :mod:`control_plugins.common`.

=============  ========================================================  ===========================
subpackage     method                                                    config (``controller=...``)
=============  ========================================================  ===========================
``ppc/``       the paper's prescribed-performance controller             ppc
``gmlc/``      GMLC, global RBF model + constrained optimisation         gmlc
``gdoom/``     G-DOOM, keypoint graph dynamics + MPPI                    gdoom
``rl/``        an SB3 policy                                             rl
``pinv_p/``    proportional control through the Jacobian's pseudo-inverse  pinv_p
``hold/``      zero velocity                                             hold
=============  ========================================================  ===========================

A controller sees a :class:`ControlObservation` and returns joint velocities; it never sees the simulator. What the
runner logs of a step besides (a bound, its violations, a notice) it reports in :class:`ControllerDiagnostics`.
A plugin imports :mod:`control_plugins.common`, :mod:`control_plugins.registry` and :mod:`dom_tasks.common`
only. Importing this package loads neither sapien, mani_skill nor Warp's kernels.
"""

from control_plugins import gdoom, gmlc, hold, pinv_p, ppc, rl  # noqa: F401  (registers the built-in plugins)
from control_plugins.common.controller import NUM_JOINTS, Controller, ControlObservation
from control_plugins.common.diagnostics import ControllerDiagnostics
from control_plugins.registry import CONTROLLERS, available, make, register

__all__ = ["CONTROLLERS", "NUM_JOINTS", "ControlObservation", "Controller", "ControllerDiagnostics", "available",
           "make", "register"]
