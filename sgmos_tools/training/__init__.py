"""Training SG-MOS from sequence stores: samples and targets (dataset), augmentations, loss, the loop, DDP helpers,
and the batched inference shared with `segment`. Import the submodules directly; this package loads no torch."""
