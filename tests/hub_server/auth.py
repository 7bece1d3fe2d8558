"""Who is calling, and what they may do.

Tokens come from the command line as ``USER=TOKEN`` (write access) or ``USER=TOKEN:read``.
The rules follow the Hub: a token the server does not know is refused on every request (401,
with the Hub's own message, which the client uses to tell a bad token from a missing repo);
writing needs a token (401 without one); a user writes only to their own namespace (403);
private repositories are visible to their owner only (404 for anyone else, as on the Hub).

LFS uploads go to URLs this server signs, like presigned storage URLs: the client sends the
file content without its Authorization header, so the URL itself has to prove the right to write.
"""

from __future__ import annotations

import hashlib
import hmac
import secrets
from dataclasses import dataclass

from .errors import BadRequest, Forbidden, RepoNotFound, Unauthorized

INVALID_CREDENTIALS = "Invalid credentials in Authorization header"


@dataclass(frozen=True)
class Identity:
    user: str
    role: str  # "write" or "read"


class Auth:
    def __init__(self, tokens: dict[str, Identity]):
        self._tokens = dict(tokens)
        # Fresh per process: URLs signed by a server that died are void after a restart.
        self._secret = secrets.token_bytes(32)

    @classmethod
    def from_specs(cls, specs: list[str]) -> Auth:
        tokens: dict[str, Identity] = {}
        for spec in specs:
            user, sep, rest = spec.partition("=")
            token, _, role = rest.partition(":")
            role = role or "write"
            if not sep or not user or not token or role not in ("read", "write"):
                raise BadRequest(f"Invalid --token {spec!r}: expected USER=TOKEN or USER=TOKEN:read")
            tokens[token] = Identity(user=user, role=role)
        return cls(tokens)

    def identify(self, authorization: str | None) -> Identity | None:
        """The caller, None when anonymous. An unknown token is an error, not anonymity."""
        if not authorization:
            return None
        scheme, _, token = authorization.partition(" ")
        identity = self._tokens.get(token.strip()) if scheme.lower() == "bearer" else None
        if identity is None:
            raise Unauthorized(INVALID_CREDENTIALS)
        return identity

    @staticmethod
    def require_user(identity: Identity | None, action: str) -> Identity:
        if identity is None:
            raise Unauthorized(f"Authentication required to {action}: send a token (Authorization: Bearer <token>)")
        return identity

    def check_can_write(self, identity: Identity | None, namespace: str, action: str) -> Identity:
        identity = self.require_user(identity, action)
        if identity.role != "write":
            raise Forbidden(f"The token of {identity.user!r} is read-only: use a token with write access to {action}")
        if identity.user != namespace:
            raise Forbidden(
                f"You don't have the rights to {action} under the namespace {namespace!r} "
                f"(the token belongs to {identity.user!r})"
            )
        return identity

    @staticmethod
    def check_can_read(identity: Identity | None, repo_meta: dict) -> None:
        if repo_meta["private"] and (identity is None or identity.user != repo_meta["owner"]):
            # Same answer as for a missing repository: do not reveal that a private one exists.
            raise RepoNotFound(f"Repository {repo_meta['id']} not found")

    def sign(self, *parts: str) -> str:
        return hmac.new(self._secret, "\0".join(parts).encode(), hashlib.sha256).hexdigest()

    def check_signature(self, signature: str, *parts: str) -> None:
        if not hmac.compare_digest(signature, self.sign(*parts)):
            raise Forbidden("Invalid or expired signature on the upload URL: ask the LFS batch endpoint for a new one")
