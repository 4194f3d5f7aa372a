"""Shared test setup: configure Vulkan (``import dom_tasks``) before anything imports sapien."""

import dom_tasks  # noqa: F401
