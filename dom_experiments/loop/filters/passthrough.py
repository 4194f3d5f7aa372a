"""``filter=none``: the features go to the controller as the perception gave them."""

from __future__ import annotations

import numpy as np

from dom_experiments.loop.filters.base import FeatureFilter


class PassThrough(FeatureFilter):
    """No filter: every estimate is the reading itself, value for value (``(m,) -> (m,)``, m). No lag, no noise
    reduction; the default, so that runs without a filter are what they were before the filter stage existed."""

    def _start(self, p0: np.ndarray) -> None:
        return None

    def _step(self, p: np.ndarray) -> np.ndarray:
        return p.copy()
