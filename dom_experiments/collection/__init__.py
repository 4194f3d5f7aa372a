"""Data collection on the sponge tasks: perception datasets and G-DOOM motion data from random arm motions.

    from dom_experiments.collection import CollectionConfig, SetSpec, collect
    collect(CollectionConfig("DOM-SlitOpen-v1", sets=(SetSpec("train", 10, 50, {"kind": "waypoints"}),)),
            "data/slit_open")

See :mod:`dom_experiments.collection.datasets` for the files written; ``tools/collect.py`` is the CLI.
"""

from dom_experiments.collection.datasets import CollectionConfig, SetSpec, collect
from dom_experiments.collection.episodes import EpisodeRecord, record_episode
from dom_experiments.collection.motions import MOTIONS, RandomWaypoints, SmoothSinusoids, check_motion, make_motion

__all__ = ["MOTIONS", "CollectionConfig", "EpisodeRecord", "RandomWaypoints", "SetSpec", "SmoothSinusoids",
           "check_motion", "collect", "make_motion", "record_episode"]
