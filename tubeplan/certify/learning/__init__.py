"""Learning the networks: the training config and objectives, the trainer, the linear start,
checkpoints and the networks themselves."""
