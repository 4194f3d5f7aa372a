"""The controller plugin family; third-party controllers via entry-point group ``dom.controllers``."""

from control_plugins.controller import Controller
from dom_tasks.registry import Registry

CONTROLLERS: Registry[Controller] = Registry("controller", entry_point_group="dom.controllers")
register = CONTROLLERS.register
make = CONTROLLERS.make
available = CONTROLLERS.available
