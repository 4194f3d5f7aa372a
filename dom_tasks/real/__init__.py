"""The same loop on real arms: two UR3s through ur_rtde and a RealSense through pyrealsense2, and a dry run of
both on the simulator (docs/real.md).

Importing this package loads neither ur_rtde nor pyrealsense2 (nor SAPIEN): they are an optional extra
(``pip install "dom[real]"``), imported when an env is made (:mod:`dom_tasks.real.extra` names what to install
when they are missing).

* ``limits``, ``kinematics``: what every arm command passes before it is sent;
* ``standin``: a stand-in with ur_rtde's names and signatures (not ur_rtde, not a robot), for tests and dry runs;
* ``streamer``, ``arms``: the speedJ stream with its watchdog, the two arms and their start check;
* ``bridge_log``, ``clock``: every command and reading, timestamped; the wall and virtual clocks.
"""

from dom_tasks.real.extra import INSTALL_HINT, MissingRealExtra, real_extra_missing

__all__ = ["INSTALL_HINT", "MissingRealExtra", "real_extra_missing"]
