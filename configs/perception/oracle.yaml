# Ground-truth material points (privileged): the upper bound for learned extractors. Every argument of
# perception.oracle.OracleExtractor, typed and with its default, comes from its signature (schema/perception/oracle):
# noise_mm (i.i.d. Gaussian reading noise per coordinate, mm; 0: the exact points; e.g. 2.8, a learned jitter) and
# noise_seed (null: each trial's seed; an integer: this seed for every trial).
defaults:
  - /schema/perception/oracle@_here_
  - _self_
