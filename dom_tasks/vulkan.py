"""Choose the Vulkan driver SAPIEN renders with, before sapien is imported.

On a host with an NVIDIA Vulkan ICD nothing is changed. Otherwise, when Mesa's lavapipe (CPU Vulkan) is
installed, ``VK_ICD_FILENAMES`` is pointed at it: sapien would otherwise point the loader at its own
bundled ICD file, which finds no device on a GPU-less machine.

:func:`main` probes the renderer and exits 0 when SAPIEN can create a render device
(used by ``tools/setup.sh``).
"""

from __future__ import annotations

import os
from pathlib import Path

LAVAPIPE_ICD = Path("/usr/share/vulkan/icd.d/lvp_icd.json")
NVIDIA_ICDS = (
    Path("/usr/share/vulkan/icd.d/nvidia_icd.json"),
    Path("/etc/vulkan/icd.d/nvidia_icd.json"),
    Path("/usr/local/nvidia/share/vulkan/icd.d/nvidia_icd.json"),
)
_choice: str | None = None


def configure_vulkan() -> str:
    """Set ``VK_ICD_FILENAMES`` for this process if needed and say which driver was chosen.

    Returns one of ``"preset"`` (the user already set it), ``"nvidia"``, ``"lavapipe"`` or ``"none"``.
    Must run before ``import sapien`` to take effect. The first call decides; later calls repeat it.
    """
    global _choice
    if _choice is None:
        if os.environ.get("VK_ICD_FILENAMES"):
            _choice = "preset"
        elif any(p.is_file() for p in NVIDIA_ICDS):
            _choice = "nvidia"
        elif LAVAPIPE_ICD.is_file():
            os.environ["VK_ICD_FILENAMES"] = str(LAVAPIPE_ICD)
            _choice = "lavapipe"
        else:
            _choice = "none"
    return _choice


def configure_process() -> str:
    """Prepare this process for sapien / mani_skill: :func:`configure_vulkan`, and no asset-download prompts
    (nothing can be downloaded at run time: a missing ManiSkill asset must fail, not prompt).

    Called by the ``__init__`` of each dom_tasks subpackage that imports sapien (``agents``, ``scene``,
    ``tasks``), so it runs before sapien is first imported through dom. Returns the driver choice.
    """
    os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
    return configure_vulkan()


def probe_renderer() -> str:
    """Create a SAPIEN render device and return its name; raises ``RuntimeError`` if none is usable."""
    configure_vulkan()
    import sapien

    try:
        device = sapien.render.RenderSystem().device
    except RuntimeError as err:
        raise RuntimeError(f"SAPIEN found no Vulkan device ({err})") from err
    return device.name


def main() -> int:
    """Print the renderer SAPIEN will use; 0 if usable, 1 if not."""
    driver = configure_vulkan()
    try:
        name = probe_renderer()
    except RuntimeError as err:
        print(f"renderer: unusable (driver choice: {driver}): {err}")
        return 1
    print(f"renderer: {name} (driver choice: {driver})")
    return 0

