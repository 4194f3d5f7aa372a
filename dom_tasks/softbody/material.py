"""Material parameters of the soft body: Stable Neo-Hookean (Smith, de Goes, Kim 2018) plus density.

The energy density, with I_C = tr(F^T F) and J = det F, is

    psi(F) = mu/2 (I_C - 3) + lam/2 (J - alpha)^2 - mu/2 log((I_C + 1) / 4),  alpha = 1 + 3 mu / (4 lam),

where (mu, lam) are the reparametrised Lame constants mu = 4/3 mu_lin, lam = lam_lin + 5/6 mu_lin, so that
its linearisation at F = I is linear elasticity with Young's modulus E and Poisson ratio nu (and the rest
state is stress- and energy-free).
"""

from __future__ import annotations

from dataclasses import dataclass

from dom_tasks.common.checks import is_finite, is_positive, is_real, require


@dataclass(frozen=True)
class NeoHookeanMaterial:
    """Stable Neo-Hookean solid.

    Attributes:
        youngs_modulus: E, Pa (default 50 kPa: a polyurethane sponge).
        poisson_ratio: nu, in [0, 0.5) (default 0.3).
        density: rho, kg/m^3 (default 40).
    """

    youngs_modulus: float = 50e3
    poisson_ratio: float = 0.3
    density: float = 40.0

    def __post_init__(self):
        require("youngs_modulus", self.youngs_modulus, is_positive(self.youngs_modulus), "positive and finite")
        require("poisson_ratio", self.poisson_ratio, is_real(self.poisson_ratio) and 0 <= self.poisson_ratio < 0.5,
                "in [0, 0.5)")
        require("density", self.density, is_finite(self.density) and self.density >= 0, "non-negative and finite")

    @property
    def lame_linear(self) -> tuple[float, float]:
        """(mu, lambda) of linear elasticity, Pa."""
        e, nu = self.youngs_modulus, self.poisson_ratio
        return e / (2 * (1 + nu)), e * nu / ((1 + nu) * (1 - 2 * nu))

    @property
    def stable_neo_hookean(self) -> tuple[float, float, float]:
        """(mu, lam, alpha) of the Stable Neo-Hookean energy above (Pa, Pa, dimensionless)."""
        mu_lin, lam_lin = self.lame_linear
        mu, lam = 4.0 / 3.0 * mu_lin, lam_lin + 5.0 / 6.0 * mu_lin
        return mu, lam, 1.0 + 0.75 * mu / lam
