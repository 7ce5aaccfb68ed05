"""Shared network blocks: image encoders, flow net, action autoencoder, DiT, 1D U-Net, schedules."""
