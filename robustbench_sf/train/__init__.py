"""Demonstrations, datasets, training, checkpoints, videos and exports."""
