"""GMLC (Yu et al., IEEE T-RO, arXiv 2205.04004): a global RBF Jacobian, adapted online, through a
constrained optimisation; the paper's first baseline. Selected by ``controller=gmlc``."""

from control_plugins.gmlc.gmlc import GMLCController, limit_keypoint_errors

__all__ = ["GMLCController", "limit_keypoint_errors"]
