# PPC (the paper's law, eq. 18 and 21) with two of dom's own choices changed for learned features (README,
# Perception, "Where the drift goes"): both are options the paper leaves open or states without units.
# - damping 0.05 m/rad (ppc: 0.001): the fixed-pixel Key-Grid features' Jacobian has singular values from ~0.86 down to
#   ~0.012 m/rad on Task A; a damping below the smallest lets the direction the features barely see (where the ROI
#   material slides along the surface unseen) dominate every command.
# - kz 1e-4 m^2/s (ppc: 1, the paper's "Kz = I" read in metres): z = e / (phi^2 - e^2) is ~1e4 e inside a 1 cm bound,
#   so with kz = 1 the barrier term saturates the command at the joint speed limit for any error (every step of
#   every PPC trial measured); kz = mu_inf^2 x 1/s (Task A's 1 cm bound) makes it comparable with K1 e inside the
#   bounds, and it still grows without limit toward them.
defaults:
  - ppc
  - _self_
damping: 0.05
kz: 1.0e-4
