"""One episode: seeded random streams, scene fingerprints, the perturbed rollout."""
