"""dom_tasks: ManiSkill3 sponge tasks, the dual-UR3 agent and the Warp soft-body engine.

Importing this package only configures the process (the Vulkan driver, see :mod:`dom_tasks.vulkan`, and
no asset-download prompts); import it before ``sapien`` or ``mani_skill`` for that to take effect.
"""

import os

from dom_tasks.vulkan import configure_vulkan

VULKAN_DRIVER = configure_vulkan()
# Nothing can be downloaded at run time: a missing ManiSkill asset must fail, not prompt.
os.environ.setdefault("MS_SKIP_ASSET_DOWNLOAD_PROMPT", "1")
