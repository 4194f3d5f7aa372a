"""dom_tasks: the bottom layer: ManiSkill3 sponge tasks, the dual-UR3 agent, the scene and the Warp soft body.

* ``tasks/``: the three sponge tasks (``import dom_tasks.envs`` registers them with ManiSkill and gymnasium);
* ``agents/``: the UR3 agent and the two-arm helpers;
* ``scene/``: the top camera, the ArUco marker, the sponge's render mesh;
* ``softbody/``: the quasi-static FEM (model, state, solver);
* ``common/``: leaf helpers every layer may import (plugin registry, point-cloud operations, joint count).

Importing this package (or ``dom_tasks.common``, ``dom_tasks.softbody``) configures nothing and loads no
sapien; the subpackages that import sapien (``agents``, ``scene``, ``tasks``) first call
:func:`dom_tasks.vulkan.configure_process` (the Vulkan driver, no asset-download prompts). Code here never
imports the plugin families or the experiment layer.
"""
