# No ablation: the paper's model.
name: none
