"""Errors raised by the storage and auth layers, carrying what the Hub would answer.

The ``huggingface_hub`` client classifies failures by status code and by the ``X-Error-Code``
header (``RepoNotFound``, ``RevisionNotFound``, ``EntryNotFound``), and shows the
``X-Error-Message`` header to the user. Each error here knows all three, so the HTTP layer has
a single place that turns any of them into a response.
"""

from __future__ import annotations


class HubError(Exception):
    status = 400
    code: str | None = None

    def __init__(self, message: str):
        super().__init__(message)
        self.message = message


class BadRequest(HubError):
    status = 400


class Unauthorized(HubError):
    status = 401


class Forbidden(HubError):
    status = 403


class RepoNotFound(HubError):
    status = 404
    code = "RepoNotFound"


class RevisionNotFound(HubError):
    status = 404
    code = "RevisionNotFound"


class EntryNotFound(HubError):
    status = 404
    code = "EntryNotFound"

    def __init__(self, message: str, commit: str | None = None):
        super().__init__(message)
        # The client caches "this file does not exist at this commit" when it knows the commit.
        self.commit = commit


class NotFound(HubError):
    status = 404


class Conflict(HubError):
    status = 409

    def __init__(self, message: str, url: str | None = None):
        super().__init__(message)
        # `create_repo(exist_ok=True)` reads `url` from the body of a 409.
        self.url = url


class PreconditionFailed(HubError):
    status = 412


class PayloadTooLarge(HubError):
    status = 413


class RangeNotSatisfiable(HubError):
    status = 416

    def __init__(self, message: str, size: int):
        super().__init__(message)
        self.size = size


class NotImplementedByServer(HubError):
    status = 501
