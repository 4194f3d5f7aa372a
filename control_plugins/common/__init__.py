"""Pieces every controller plugin shares: the interface, the RBF Jacobian, calibration and command shaping.

* :mod:`~control_plugins.common.controller`: :class:`Controller`, :class:`ControlObservation`, ``NUM_JOINTS``;
* :mod:`~control_plugins.common.diagnostics`: :class:`ControllerDiagnostics`, what a controller reports of a step;
* :mod:`~control_plugins.common.calibration`: the paper's random calibration motions (:class:`CalibrationData`);
* :mod:`~control_plugins.common.rbf_jacobian`: the adaptive RBF network estimate of the deformation Jacobian;
* :mod:`~control_plugins.common.estimator_controller`: the base of controllers built on that estimate;
* :mod:`~control_plugins.common.command`, :mod:`~control_plugins.common.bounded_command`: damped pseudo-inverse,
  speed saturation, box-constrained least squares.

Nothing here registers a plugin, and nothing here imports a plugin subpackage.
"""
