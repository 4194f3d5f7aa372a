"""The oracle: the env's ground-truth material points as features, the upper bound for every extractor.
Selected by ``perception=oracle``."""

from perception.oracle.oracle import OracleExtractor

__all__ = ["OracleExtractor"]
