# Ground-truth material points (privileged): the upper bound for learned extractors.
name: oracle
num_keypoints: 32
