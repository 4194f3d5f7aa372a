"""Scene pieces shared by the sponge tasks: the top camera, the ArUco marker, the sponge's render mesh."""

from dom_tasks.vulkan import configure_process

configure_process()  # before sapien is imported
