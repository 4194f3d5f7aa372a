"""The oracle: the env's ground-truth material points as features, the upper bound for every extractor.
Selected by ``perception=oracle``; ``perception.noise_mm=2.8`` adds seeded i.i.d. Gaussian reading noise (mm per
coordinate) to every reading, a stand-in for a learned extractor's jitter."""

from perception.oracle.oracle import OracleExtractor

__all__ = ["OracleExtractor"]
