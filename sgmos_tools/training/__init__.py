"""Training SG-MOS from sequence stores: samples and targets (dataset), augmentations, loss, the loop, DDP helpers,
the network a run starts from (compose), and the batched inference shared with `segment`. Import the submodules
directly; this package loads no torch."""
