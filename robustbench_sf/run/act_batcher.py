"""One forward pass per round of clients: concurrent ``act`` requests to a shared (stateless) policy,
gathered and answered by one ``act_batch`` call. Every wire ``sfbench serve`` speaks uses it.

Each request carries its own window and its own episode's numpy generator, and ``act_batch`` draws
each window's noise from that window's generator, so a batched answer equals the one ``act`` would
give alone (tests/test_remote.py checks it on the sfbench wire, the equality benchmark on all three).
"""
from __future__ import annotations

import queue
import threading
import time


class ActBatcher:
    """Answers ``act(window, rng)`` from any number of threads with ``policy.act_batch`` calls of at
    most ``max_batch`` windows, each gathered for at most ``max_wait_s`` (s) after its first request.
    ``lock`` (optional) is held around each call, shared with the owner's other uses of the policy."""

    def __init__(self, policy, max_batch: int, max_wait_s: float, lock: threading.Lock | None = None):
        self.policy, self.max_batch, self.max_wait_s = policy, int(max_batch), float(max_wait_s)
        self.lock = lock or threading.Lock()
        self.batches_served = 0
        """``act_batch`` calls made (requests answered / this = the mean batch)."""
        self._queue: queue.Queue = queue.Queue()
        threading.Thread(target=self._gather, daemon=True).start()

    def act(self, window: dict, rng):
        """The chunk (T_p, 7) for ``window``, drawn from ``rng`` (advanced as ``act`` would); blocks
        until the batch it joined is answered; re-raises that batch's error."""
        slot = {"window": window, "rng": rng, "done": threading.Event()}
        self._queue.put(slot)
        slot["done"].wait()
        if "error" in slot:
            raise slot["error"]
        return slot["chunk"]

    def _gather(self) -> None:
        while True:
            slots = [self._queue.get()]
            deadline = time.monotonic() + self.max_wait_s
            while len(slots) < self.max_batch:
                left = deadline - time.monotonic()
                try:
                    slots.append(self._queue.get(timeout=left) if left > 0 else self._queue.get_nowait())
                except queue.Empty:
                    break
            try:
                with self.lock:
                    chunks = self.policy.act_batch([s["window"] for s in slots], [s["rng"] for s in slots])
                    self.batches_served += 1
                for s, chunk in zip(slots, chunks):
                    s["chunk"] = chunk
            except Exception as exc:  # noqa: BLE001  (each waiting request gets the error)
                for s in slots:
                    s["error"] = exc
            for s in slots:
                s["done"].set()
