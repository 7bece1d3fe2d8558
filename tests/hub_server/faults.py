"""Fault injection: make the server die in the middle of a push, for failure tests.

``--fail-at EVENT:N`` makes the process exit the N-th time EVENT happens:

    commit      inside the N-th commit request, after the new commit record is on disk and
                before the branch moves: the worst moment for a crash, used to show that
                nothing half-written is ever published.
    lfs-upload  after the N-th LFS object is stored, before its PUT is answered. (The client
                retries LFS uploads with back-off for about 23 s before giving up, so this mode
                is slow to surface as an error.)

The process ends with ``os._exit``, which drops every open connection without a response, as a
crash or a kill would; no cleanup runs, which is the point.
"""

from __future__ import annotations

import os
import sys
import threading

from .errors import BadRequest

EVENTS = ("commit", "lfs-upload")
EXIT_CODE = 75  # distinct from crashes and from the signal exit codes, so a test can tell


class FaultPlan:
    def __init__(self, spec: str | None = None):
        self.event: str | None = None
        self.at = 0
        if spec:
            event, _, count = spec.partition(":")
            if event not in EVENTS or not count.isdigit() or int(count) < 1:
                raise BadRequest(f"Invalid --fail-at {spec!r}: expected EVENT:N with EVENT in {EVENTS} and N >= 1")
            self.event, self.at = event, int(count)
        self._seen = 0
        self._lock = threading.Lock()

    def reached(self, event: str) -> None:
        if event != self.event:
            return
        with self._lock:
            self._seen += 1
            if self._seen == self.at:
                sys.stderr.write(f"hub_server: injected fault: dying at {event} #{self.at}\n")
                sys.stderr.flush()
                os._exit(EXIT_CODE)
