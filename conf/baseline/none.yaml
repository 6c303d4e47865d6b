# No baseline: the paper's model (learned from inferred point clouds).
name: none
