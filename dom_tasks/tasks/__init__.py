"""The sponge tasks; ``import dom_tasks.envs`` registers them."""
