"""The null baseline (zero joint velocity). Selected by ``controller=hold``."""

from control_plugins.hold.hold import HoldController

__all__ = ["HoldController"]
