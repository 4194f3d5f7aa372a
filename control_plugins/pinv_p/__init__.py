"""The plain baseline: proportional control through the calibrated Jacobian's pseudo-inverse.
Selected by ``controller=pinv_p``."""

from control_plugins.pinv_p.pinv_p import PseudoInversePController

__all__ = ["PseudoInversePController"]
