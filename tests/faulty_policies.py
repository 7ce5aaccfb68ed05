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
        mark = os.environ.get("SFBENCH_TEST_HANG_MARK")
        if mark:  # tells a test that the worker is now inside the hang
            open(mark, "w").close()
        time.sleep(3600)


class LeakingPolicy(RandomPolicy):
    """Keeps 400 MB (touched pages) per act() call, never frees it: five calls (a 40-step episode of
    8-action chunks) hold 2 GB, over a 1500 MB ceiling whatever the worker held before (at 200 MB a
    call a worker that started under 500 MB finished its episode under the ceiling once)."""
    name = "leaking"
    kept: list = []

    def act(self, window, rng):
        self.kept.append(np.ones(50_000_000))
        return super().act(window, rng)


class SlowPolicy(RandomPolicy):
    """A healthy random policy that takes ``$SFBENCH_TEST_SLOW_S`` seconds (default 0.02) per act()
    call (for concurrent-run tests); its records do not depend on the delay."""
    name = "slow"

    def act(self, window, rng):
        time.sleep(float(os.environ.get("SFBENCH_TEST_SLOW_S", "0.02")))
        return super().act(window, rng)


def poisoned(rng) -> bool:
    """A fixed property of an episode key (its policy stream's seed), true for about a third."""
    return sum(int(x) for x in rng.bit_generator.seed_seq.entropy) % 3 == 0


class _BatchingRandom(RandomPolicy):
    batches = True

    def act_batch(self, windows, rngs):
        if any(poisoned(r) for r in rngs):
            self.fail()
        return [RandomPolicy.act(self, w, r) for w, r in zip(windows, rngs)]

    def act(self, window, rng):
        return self.act_batch([window], [rng])[0]


class PoisonedAbortingPolicy(_BatchingRandom):
    """Batches like a network policy; aborts the process on any call that includes a poisoned
    episode (so a whole lockstep block dies with it)."""
    name = "poisoned_aborting"

    def fail(self):
        os.abort()


class PoisonedHangingPolicy(_BatchingRandom):
    """Batches; hangs for ever on any call that includes a poisoned episode."""
    name = "poisoned_hanging"

    def fail(self):
        time.sleep(3600)


class SlowBatchingPolicy(RandomPolicy):
    """Random actions, stepped in lockstep blocks (``batches``), 50 ms a round (a round is one
    action chunk); from the second round on it touches ``$SFBENCH_TEST_BLOCK_MARK`` (when set) and
    then takes 0.5 s a round: a test's signal, sent once it sees the mark, lands mid-block with at
    least three rounds (1.5 s) of the block still to run (a 40-step episode is 5 rounds), however
    loaded the machine (with 50 ms rounds a loaded test process sometimes signalled after the block
    had ended). The signal-and-resume test's policy."""
    name = "slow_batching"
    batches = True
    rounds = 0

    def act_batch(self, windows, rngs):
        SlowBatchingPolicy.rounds += 1
        mark = os.environ.get("SFBENCH_TEST_BLOCK_MARK")
        if mark and SlowBatchingPolicy.rounds >= 2:
            open(mark, "w").close()
            time.sleep(0.5)
        else:
            time.sleep(0.05)
        return [self.act(w, r) for w, r in zip(windows, rngs)]


class CountingPolicy(RandomPolicy):
    """The random policy, counting its act() calls in the class (for in-process runs)."""
    name = "counting"
    calls = 0

    def act(self, window, rng):
        type(self).calls += 1
        return super().act(window, rng)
