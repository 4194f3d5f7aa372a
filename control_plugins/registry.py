"""The controller plugin family; third-party controllers via entry-point group ``dom.controllers``."""

from control_plugins.common.controller import Controller
from dom_tasks.common.registry import Registry

CONTROLLERS: Registry[Controller] = Registry("controller", entry_point_group="dom.controllers")
register = CONTROLLERS.register
make = CONTROLLERS.make
available = CONTROLLERS.available
