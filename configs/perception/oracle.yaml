# Ground-truth material points (privileged): the upper bound for learned extractors.
name: oracle
num_keypoints: 32
noise_mm: 0.0     # i.i.d. Gaussian reading noise per coordinate, mm (0: the exact points); e.g. 2.8, a learned jitter
noise_seed: null  # null: the noise is seeded by each trial's seed; an integer: this seed for every trial
