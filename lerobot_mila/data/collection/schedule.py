"""Scheduling: which attempts run, and in which order they are written.

Attempt j runs with seed ``seed + j`` on group ``j % n_groups`` (an object, or the skills set);
failed attempts are retried with the group's next index, and results are committed in index
order, so the dataset is the same whatever the number of workers.
"""

from __future__ import annotations

import heapq

from lerobot_mila.data.collection.attempt import AttemptResult
from lerobot_mila.data.collection.spec import CollectionSpec

class _Schedule:
    """Deterministic attempts: group g (an object, or the skills set) tries indices g, g+n, g+2n, ...
    until it has `episodes` successes. Attempts are created only as needed (no surplus) and
    committed in index order."""

    def __init__(self, spec: CollectionSpec, committed: list[dict]):
        self.spec = spec
        n = spec.n_groups
        self.successes = [0] * n
        self.failures = [0] * n
        self.next_k = [0] * n
        self.outstanding = [0] * n
        for attempt in committed:
            g = spec.group_of(attempt["index"])
            self.next_k[g] = max(self.next_k[g], (attempt["index"] - g) // n + 1)
            if attempt["outcome"] == "written":
                self.successes[g] += 1
            else:
                self.failures[g] += 1
        self.pending: list[int] = []
        self.running: set[int] = set()
        self.done: dict[int, AttemptResult | None] = {}  # None: the attempt was lost (error)
        self.refill()

    def refill(self) -> None:
        n = self.spec.n_groups
        for g in range(n):
            while (
                self.successes[g] + self.outstanding[g] < self.spec.episodes
                and self.failures[g] < self.spec.max_failures_per_group
            ):
                heapq.heappush(self.pending, g + self.next_k[g] * n)
                self.next_k[g] += 1
                self.outstanding[g] += 1

    def take(self) -> int | None:
        if not self.pending:
            return None
        index = heapq.heappop(self.pending)
        self.running.add(index)
        return index

    def finish(self, index: int, result: AttemptResult, good: bool) -> None:
        g = self.spec.group_of(index)
        self.running.discard(index)
        self.outstanding[g] -= 1
        if good:
            self.successes[g] += 1
        else:
            self.failures[g] += 1
        self.done[index] = result
        self.refill()

    def lose(self, index: int) -> None:
        """The attempt raised: it stays unwritten and blocks every later attempt from being written."""
        self.running.discard(index)
        self.done[index] = None

    def committable(self):
        while self.done:
            first = min(self.done)
            blockers = [i for i in (*self.pending, *self.running) if i < first]
            if blockers or self.done[first] is None:
                return
            yield self.done.pop(first)

    @property
    def finished(self) -> bool:
        return not self.pending and not self.running

    def given_up(self) -> list[int]:
        return [g for g in range(self.spec.n_groups) if self.successes[g] < self.spec.episodes]
