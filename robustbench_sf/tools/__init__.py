"""Commands built on the rest: probe, selftest, sweep, latency, preview, estimate, reproduce."""
