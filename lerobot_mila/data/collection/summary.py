"""The summary of a collection: what was written, what was dropped, and where the time went.

:class:`CollectionSummary` is what :func:`~lerobot_mila.data.collection.collect` returns (and what
its errors carry); ``str()`` gives the report the command line prints.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from lerobot_mila.data.collection.sidecar import SIDECAR

@dataclass
class CollectionSummary:
    kind: str
    root: Path
    repo_id: str
    status: str  # complete | incomplete | interrupted | failed
    workers: int
    elapsed_s: float
    target_episodes: int
    total_episodes: int = 0
    total_frames: int = 0
    episodes_written: int = 0  # in this run
    frames_written: int = 0
    attempts: int = 0  # demonstrations run in this run
    successes: int = 0
    dropped: list[dict] = field(default_factory=list)  # seed, object, reason
    resumed: bool = False
    notes: list[str] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)  # seconds, summed over processes
    bytes_on_disk: int = 0
    pushed: object | None = None
    written_at: list[float] = field(default_factory=list)  # seconds from the start, per written episode

    @property
    def episodes_per_minute(self) -> float:
        return 60.0 * self.episodes_written / self.elapsed_s if self.elapsed_s > 0 else 0.0

    def time_shares(self) -> dict[str, float]:
        parts = {k: self.timings.get(k, 0.0) for k in ("render", "simulate", "demonstrator", "write")}
        total = sum(parts.values())
        return {k: v / total for k, v in parts.items()} if total > 0 else {}

    def __str__(self) -> str:
        verb = {"complete": "Collected", "incomplete": "Collected", "interrupted": "Stopped:", "failed": "Failed:"}
        lines = [
            f"{verb.get(self.status, self.status)} {self.kind} dataset at {self.root} ({self.repo_id}): "
            f"{self.total_episodes}/{self.target_episodes} episodes, {self.total_frames} frames, "
            f"{self.bytes_on_disk / 1e6:.1f} MB on disk."
        ]
        if self.attempts:
            lines.append(
                f"This run: {self.episodes_written} episodes ({self.frames_written} frames) in "
                f"{self.elapsed_s:.0f} s, {self.episodes_per_minute:.1f} episodes/min with {self.workers} worker(s); "
                f"the demonstrator succeeded in {self.successes}/{self.attempts} attempts"
                + (f", {len(self.dropped)} failed demonstration(s) dropped" if self.dropped else ", none dropped")
                + "."
            )
        for d in self.dropped[:5]:
            lines.append(f"  dropped: seed {d['seed']} ({d['object']}): {d['reason']}")
        if len(self.dropped) > 5:
            lines.append(f"  ... and {len(self.dropped) - 5} more (all in {SIDECAR})")
        shares = self.time_shares()
        if shares:
            lines.append("Time: " + ", ".join(f"{k} {100 * v:.0f}%" for k, v in shares.items()) + ".")
        lines += self.notes
        if self.pushed is not None:
            lines.append(str(self.pushed))
        return "\n".join(lines)
