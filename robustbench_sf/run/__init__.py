"""Running evaluations: the run spec, blocks, workers, Ray, adaptive stopping, remote policies."""
