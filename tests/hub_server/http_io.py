"""HTTP plumbing for the test Hub server: request bodies, query parameters, JSON and error responses.

Nothing here knows about repositories. `JsonRequestHandler` reads bodies sent with a
Content-Length or with chunked transfer encoding (httpx streams file uploads of unknown length
that way), sends every response with a Content-Length (the connection is kept alive, HTTP/1.1),
and turns a `HubError` into the status code, `X-Error-Code` and `X-Error-Message` headers and JSON
body that huggingface_hub reads.
"""

from __future__ import annotations

import json
import re
import sys
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler
from urllib.parse import parse_qs

from .errors import BadRequest, Conflict, EntryNotFound, HubError, PayloadTooLarge, RangeNotSatisfiable

MAX_JSON_BODY = 64 * 1024 * 1024  # JSON and form payloads; far above anything the client sends
_READ_BLOCK = 1024 * 1024
_RANGE_RE = re.compile(r"^bytes=(\d*)-(\d*)$")


class JsonRequestHandler(BaseHTTPRequestHandler):
    # HTTP/1.1 keep-alive, as the client expects from the Hub; every response carries its length.
    protocol_version = "HTTP/1.1"
    # Set by the subclass per request: parsed query string, and whether a body is still unread
    # (then the connection must close, or the body would be parsed as the next request).
    query: dict[str, list[str]]
    _body_pending: bool

    # ---- requests ------------------------------------------------------------------------

    def _has_body(self) -> bool:
        if "chunked" in self.headers.get("Transfer-Encoding", "").lower():
            return True
        length = self.headers.get("Content-Length") or "0"
        return not length.isdigit() or int(length) > 0  # a malformed length counts as an unread body

    def _content_length(self) -> int:
        length = self.headers.get("Content-Length") or "0"
        if not length.isdigit():
            raise BadRequest(f"Malformed Content-Length {length!r}")
        return int(length)

    def _iter_body(self, limit: int) -> Iterator[bytes]:
        if "chunked" in self.headers.get("Transfer-Encoding", "").lower():
            yield from self._iter_chunked(limit)
        else:
            length = self._content_length()
            if length > limit:
                raise PayloadTooLarge(f"Request body of {length} bytes is over the limit of {limit} bytes")
            remaining = length
            while remaining > 0:
                block = self.rfile.read(min(_READ_BLOCK, remaining))
                if not block:
                    raise BadRequest("The connection closed in the middle of the request body")
                remaining -= len(block)
                yield block
        self._body_pending = False

    def _iter_chunked(self, limit: int) -> Iterator[bytes]:
        total = 0
        # Each pass reads one non-empty chunk and `total` is capped by `limit`: the loop is bounded.
        while True:
            line = self.rfile.readline(1024)
            if not line:
                raise BadRequest("The connection closed in the middle of a chunked body")
            try:
                size = int(line.split(b";")[0].strip(), 16)
            except ValueError:
                raise BadRequest(f"Malformed chunk size line {line[:40]!r}") from None
            if size == 0:
                for _ in range(64):  # trailer lines, up to the blank line that ends the body
                    if self.rfile.readline(8192) in (b"\r\n", b"\n", b""):
                        break
                return
            total += size
            if total > limit:
                raise PayloadTooLarge(f"Request body is over the limit of {limit} bytes")
            remaining = size
            while remaining > 0:
                block = self.rfile.read(min(_READ_BLOCK, remaining))
                if not block:
                    raise BadRequest("The connection closed in the middle of a chunk")
                remaining -= len(block)
                yield block
            self.rfile.readline(8)  # the CRLF after the chunk data

    def _read_body(self, limit: int) -> bytes:
        return b"".join(self._iter_body(limit))

    def _read_json(self) -> dict:
        raw = self._read_body(MAX_JSON_BODY)
        if not raw.strip():
            return {}
        try:
            data = json.loads(raw)
        except json.JSONDecodeError as err:
            raise BadRequest(f"Request body is not JSON: {err}") from None
        if not isinstance(data, dict):
            raise BadRequest("Request body must be a JSON object")
        return data

    def _read_form(self) -> dict[str, list[str]]:
        raw = self._read_body(MAX_JSON_BODY).decode("utf-8", errors="replace")
        if "json" in self.headers.get("Content-Type", ""):
            data = json.loads(raw or "{}")
            return {k: v if isinstance(v, list) else [v] for k, v in data.items()}
        return parse_qs(raw)

    def _flag(self, name: str) -> bool:
        return self.query.get(name, ["false"])[0].lower() in ("1", "true", "yes")

    def _int_param(self, name: str, default: int) -> int:
        try:
            return int(self.query.get(name, [str(default)])[0])
        except ValueError:
            raise BadRequest(f"Query parameter {name!r} must be an integer") from None

    def _base_url(self) -> str:
        host = self.headers.get("Host") or "%s:%d" % self.server.server_address[:2]
        return f"http://{host}"

    # ---- responses -----------------------------------------------------------------------

    def _send_json(self, data, status: int = 200, headers: dict | None = None, content_type: str = "application/json"):
        body = json.dumps(data).encode()
        self.send_response(status)
        for key, value in (headers or {}).items():
            self.send_header(key, value)
        self.send_header("Content-Type", content_type)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _send_error(self, err: HubError, status: int | None = None) -> None:
        # Header values must be one latin-1 line; the full message also goes in the JSON body.
        one_line = err.message.replace("\r", " ").replace("\n", " ")
        headers = {"X-Error-Message": one_line.encode("ascii", "replace").decode()}
        if err.code:
            headers["X-Error-Code"] = err.code
        body: dict = {"error": err.message}
        if isinstance(err, EntryNotFound) and err.commit:
            headers["X-Repo-Commit"] = err.commit
        if isinstance(err, Conflict) and err.url:
            body["url"] = err.url
        if isinstance(err, RangeNotSatisfiable):
            headers["Content-Range"] = f"bytes */{err.size}"
        try:
            self._send_json(body, status=status or err.status, headers=headers)
        except (BrokenPipeError, ConnectionResetError):
            self.close_connection = True

    def log_message(self, format, *args):  # noqa: A002 (BaseHTTPRequestHandler's signature)
        if getattr(self.server, "verbose", False):
            sys.stderr.write("hub_server: %s %s\n" % (self.address_string(), format % args))


def parse_range(header: str | None, size: int) -> tuple[int, int] | None:
    """One `bytes=` range -> inclusive (start, end); None to send the whole file."""
    if not header:
        return None
    match = _RANGE_RE.match(header.strip())
    if match is None or (not match[1] and not match[2]):
        return None  # several ranges or another unit: ignoring Range is allowed by RFC 9110
    if not match[1]:
        suffix = int(match[2])
        if suffix == 0:
            raise RangeNotSatisfiable(f"Empty suffix range {header!r}", size)
        return max(0, size - suffix), size - 1
    start = int(match[1])
    end = min(int(match[2]), size - 1) if match[2] else size - 1
    if start >= size or start > end:
        raise RangeNotSatisfiable(f"Range {header!r} is outside the file's {size} bytes", size)
    return start, end
