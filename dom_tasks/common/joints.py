"""The dual arm's joint count: two 6-DoF UR3s, joints ordered left arm then right arm."""

ARM_DOF = 6
"""Joints per arm."""
NUM_JOINTS = 2 * ARM_DOF
"""Joints of the dual arm: the length of ``q``, ``q_dot`` and every action (12)."""
