"""Training and inference engine (issue #7): train loop, checkpoints, DDP, inference."""
