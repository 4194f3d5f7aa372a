# @package _global_
# The default experiment, named: the oracle's ground-truth material points and the paper's PPC (configs/experiment.yaml).
preset: oracle
