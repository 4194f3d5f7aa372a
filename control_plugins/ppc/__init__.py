"""PPC: the paper's prescribed-performance controller with a barrier Lyapunov function (sec. III-B, III-C).

Selected by ``controller=ppc`` (``configs/controller/ppc.yaml``); ``controller.prediction_step`` > 0 adds a
prediction-error update of the RBF weights, ``controller.damping`` and ``controller.kz`` condition it for learned
features (the presets ``experiment=keygrid*``). :mod:`.performance` holds the shrinking bounds (eq. 11),
:mod:`.transformed_error` the transformed error and its gain (eq. 12-19), :mod:`.ppc` the control and
adaptation laws (eq. 18, 21).
"""

from control_plugins.ppc.ppc import PPCController

__all__ = ["PPCController"]
