"""The optional extra of the real bridge: ``ur_rtde`` (the arms) and ``pyrealsense2`` (the camera), imported only
when a real (or dry-run) env is made, never by ``import dom_tasks.real``.

Install it with ``pip install "dom[real]"`` (or ``DOM_REAL=1 bash tools/setup.sh``); pyrealsense2 also needs
Debian's ``libusb-1.0-0`` (``apt-get install libusb-1.0-0``). A missing piece raises :class:`MissingRealExtra`
naming what to install.
"""

from __future__ import annotations

import importlib
from types import ModuleType

INSTALL_HINT = ('pip install "dom[real]" (or DOM_REAL=1 bash tools/setup.sh), and for pyrealsense2 Debian\'s '
                "libusb-1.0-0 (apt-get install libusb-1.0-0)")
"""What to run when the extra is missing."""

REAL_MODULES = {"rtde_control": "ur-rtde", "rtde_receive": "ur-rtde", "pyrealsense2": "pyrealsense2"}
"""The extra's modules and the pip package of each."""


class MissingRealExtra(ImportError):
    """The real bridge's optional extra (or libusb under it) is not installed; the message says what to install."""


def import_real(module: str) -> ModuleType:
    """Module ``module`` of the extra (one of :data:`REAL_MODULES`); :class:`MissingRealExtra` naming the extra,
    the pip package and libusb when it does not import."""
    if module not in REAL_MODULES:
        raise ValueError(f"module must be one of {sorted(REAL_MODULES)}, got {module!r}")
    try:
        return importlib.import_module(module)
    except ImportError as err:
        libusb = " (libusb-1.0 is missing: apt-get install libusb-1.0-0)" if "libusb" in str(err) else ""
        raise MissingRealExtra(f"the real bridge needs {module} (pip package {REAL_MODULES[module]}), which does "
                               f"not import{libusb}: {err}. Install the extra: {INSTALL_HINT}") from err


def real_extra_missing(modules: tuple[str, ...] = tuple(REAL_MODULES)) -> str | None:
    """Why ``modules`` of the extra (default: all of it) do not import (the first that fails, with what to
    install), or None when they do."""
    for module in modules:
        try:
            import_real(module)
        except MissingRealExtra as err:
            return str(err)
    return None
