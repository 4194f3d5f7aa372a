"""G-DOOM (Ma, Hsu, Lee, ICRA 2022): learned keypoint graph dynamics + sampling MPC, the paper's second
baseline. Selected by ``controller=gdoom``; trained by ``tools/train_gdoom.py``.

* :mod:`.dynamics`: the keypoint graph dynamics network and its checkpoint;
* :mod:`.motion_data`: the random-motion episodes it is trained on;
* :mod:`.training`: its offline training and one-step error;
* :mod:`.planner`: the MPPI planner;
* :mod:`.gdoom`: the controller plugin tying them together.
"""

from control_plugins.gdoom.gdoom import GDOOMController

__all__ = ["GDOOMController"]
