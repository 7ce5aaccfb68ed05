"""Policies that fail the way real ones do, for the fault-containment tests (imported by spawned
workers as ``faulty_policies:Name``; tests/ is on their sys.path)."""
import ctypes
import os
import time

import numpy as np

from robustbench_sf.policies.base import RandomPolicy


class AbortingPolicy(RandomPolicy):
    name = "aborting"

    def act(self, window, rng):
        os.abort()


class SegfaultingPolicy(RandomPolicy):
    name = "segfaulting"

    def act(self, window, rng):
        ctypes.string_at(0)


class HangingPolicy(RandomPolicy):
    name = "hanging"

    def act(self, window, rng):
        time.sleep(3600)


class LeakingPolicy(RandomPolicy):
    """Keeps 200 MB (touched pages) per act() call, never frees it."""
    name = "leaking"
    kept: list = []

    def act(self, window, rng):
        self.kept.append(np.ones(25_000_000))
        return super().act(window, rng)


class SlowPolicy(RandomPolicy):
    """A healthy random policy that takes 50 ms per act() call (for concurrent-run tests)."""
    name = "slow"

    def act(self, window, rng):
        time.sleep(0.05)
        return super().act(window, rng)
