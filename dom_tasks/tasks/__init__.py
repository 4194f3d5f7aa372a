"""The sponge tasks; ``import dom_tasks.envs`` registers them."""

from dom_tasks.vulkan import configure_process

configure_process()  # before sapien is imported
