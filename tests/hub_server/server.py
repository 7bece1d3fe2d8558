"""HTTP layer of the test Hub server: routing, request parsing, Hub-shaped responses, and the CLI.

Endpoints (the subset of the Hub API that ``huggingface_hub`` uses for LeRobot's flow):

    GET    /api/whoami-v2
    POST   /api/repos/create                               {"name", "organization", "type", "private"|"visibility"}
    POST   /api/validate-yaml                              {"content", "repoType"}
    GET    /api/{type}s/{ns}/{name}[/revision/{rev}]        repo info with `sha` and `siblings`
    GET    /api/{type}s/{ns}/{name}/refs                    branches and tags
    GET    /api/{type}s/{ns}/{name}/tree/{rev}[/{path}]     listing, `recursive`, paginated by Link
    POST   /api/{type}s/{ns}/{name}/paths-info/{rev}        form `paths=...`
    POST   /api/{type}s/{ns}/{name}/preupload/{rev}         upload mode (regular/lfs) and remote oid per file
    POST   /api/{type}s/{ns}/{name}/commit/{branch}         NDJSON: header, file, lfsFile, deletedFile, deletedFolder
    POST   /api/{type}s/{ns}/{name}/tag/{rev}               {"tag", "message"}
    DELETE /api/{type}s/{ns}/{name}/tag/{tag}               missing tag -> 404 X-Error-Code: RevisionNotFound
    POST   /api/{type}s/{ns}/{name}/branch/{branch}         {"startingPoint"}
    DELETE /api/{type}s/{ns}/{name}/branch/{branch}
    POST   /{prefix}{ns}/{name}.git/info/lfs/objects/batch  LFS batch API, "upload" with "basic" transfer
    PUT    /_lfs/upload/{oid}?size=&sig=                    signed upload URL handed out by the batch API
    POST   /_lfs/verify/{oid}                               LFS verify step
    GET|HEAD /{prefix}{ns}/{name}/resolve/{rev}/{path}      file download: ETag, X-Repo-Commit, Range

`{prefix}` is `datasets/` or `spaces/`, empty for models, as on the Hub. Revisions arrive
URL-quoted as one path segment (`refs%2Fpr%2F1`), so segments are split before decoding.

Run from the `tests` directory: ``python -m hub_server.server --root DIR --port 0 --token alice=SECRET``.
The bound port goes to stdout (``PORT=<n>``) and, atomically, to ``--port-file``.
Only loopback addresses are accepted.
"""

from __future__ import annotations

import argparse
import base64
import binascii
import json
import os
import socket
import sys
import traceback
from http.server import ThreadingHTTPServer
from pathlib import Path
from urllib.parse import parse_qs, quote, unquote, urlsplit

from .auth import Auth, Identity
from .errors import (
    BadRequest,
    Conflict,
    EntryNotFound,
    HubError,
    NotFound,
    NotImplementedByServer,
)
from .faults import FaultPlan
from .http_io import JsonRequestHandler, parse_range
from .storage import (
    DEFAULT_BRANCH,
    REPO_TYPES,
    AddFile,
    Commit,
    DeleteFile,
    DeleteFolder,
    FileEntry,
    RepoId,
    RepoStore,
    check_path,
    lfs_pointer,
)

LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
MAX_COMMIT_BODY = 512 * 1024 * 1024  # NDJSON with inline (base64) regular files of up to 10 MB each
TREE_PAGE_SIZE = 1000


class HubHTTPServer(ThreadingHTTPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, address, store: RepoStore, auth: Auth, faults: FaultPlan, verbose: bool = False):
        self.store = store
        self.auth = auth
        self.faults = faults
        self.verbose = verbose
        super().__init__(address, HubRequestHandler)


class HubRequestHandler(JsonRequestHandler):
    server_version = "lerobot-mila-test-hub/1.0"
    server: HubHTTPServer

    # ---- dispatch ------------------------------------------------------------------------

    def do_GET(self):
        self._dispatch("GET")

    def do_HEAD(self):
        self._dispatch("HEAD")

    def do_POST(self):
        self._dispatch("POST")

    def do_PUT(self):
        self._dispatch("PUT")

    def do_DELETE(self):
        self._dispatch("DELETE")

    def _dispatch(self, method: str) -> None:
        # A request body left unread would be parsed as the next request: close instead.
        self._body_pending = self._has_body()
        try:
            url = urlsplit(self.path)
            self.query = parse_qs(url.query)
            segments = [unquote(s) for s in url.path.split("/")[1:]]
            if segments and segments[-1] == "":
                segments.pop()
            # Every request with an unknown token is refused, reads included, as the Hub does.
            self.identity: Identity | None = self.server.auth.identify(self.headers.get("Authorization"))
            handler, args = self._route(method, segments)
            handler(*args)
        except HubError as err:
            self._send_error(err)
        except (BrokenPipeError, ConnectionResetError):
            self.close_connection = True
        except Exception as err:  # a server bug: answer 500 and show the traceback in the server log
            traceback.print_exc()
            self._send_error(HubError(f"Internal error in the test hub server: {err!r}"), status=500)
        finally:
            if self._body_pending:
                self.close_connection = True

    def _route(self, method: str, seg: list[str]):
        if seg[:1] == ["api"]:
            return self._route_api(method, seg[1:])
        if seg[:2] == ["_lfs", "upload"] and len(seg) == 3 and method == "PUT":
            return self.lfs_upload, (seg[2],)
        if seg[:2] == ["_lfs", "verify"] and len(seg) == 3 and method == "POST":
            return self.lfs_verify, (seg[2],)
        repo_type, rest = "model", seg
        if seg and seg[0] in ("datasets", "spaces"):
            repo_type, rest = seg[0][:-1], seg[1:]
        if len(rest) == 6 and rest[1].endswith(".git") and rest[2:] == ["info", "lfs", "objects", "batch"]:
            if method == "POST":
                return self.lfs_batch, (RepoId(repo_type, rest[0], rest[1][: -len(".git")]),)
        if len(rest) >= 5 and rest[2] == "resolve" and method in ("GET", "HEAD"):
            return self.resolve_file, (RepoId(repo_type, rest[0], rest[1]), rest[3], "/".join(rest[4:]))
        raise NotFound(f"No such endpoint on this test server: {method} {self.path}")

    def _route_api(self, method: str, seg: list[str]):
        if seg == ["whoami-v2"] and method == "GET":
            return self.whoami, ()
        if seg == ["repos", "create"] and method == "POST":
            return self.create_repo, ()
        if seg == ["validate-yaml"] and method == "POST":
            return self.validate_yaml, ()
        if len(seg) >= 3 and seg[0] in tuple(f"{t}s" for t in REPO_TYPES):
            repo = RepoId(seg[0][:-1], seg[1], seg[2])
            verb, args = (seg[3], seg[4:]) if len(seg) > 3 else ("", [])
            if method == "GET" and verb == "":
                return self.repo_info, (repo, None)
            if method == "GET" and verb == "refs":
                return self.list_refs, (repo,)
            if method == "GET" and verb == "tree" and args:
                return self.list_tree, (repo, args[0], "/".join(args[1:]))
            # The rest take one revision, tag or branch name (one quoted segment from the client).
            with_ref = {
                ("GET", "revision"): self.repo_info,
                ("POST", "paths-info"): self.paths_info,
                ("POST", "preupload"): self.preupload,
                ("POST", "commit"): self.commit,
                ("POST", "tag"): self.create_tag,
                ("DELETE", "tag"): self.delete_tag,
                ("POST", "branch"): self.create_branch,
                ("DELETE", "branch"): self.delete_branch,
            }
            handler = with_ref.get((method, verb))
            if handler is not None and args:
                return handler, (repo, "/".join(args))
        raise NotFound(f"No such endpoint on this test server: {method} {self.path}")

    # ---- account and repositories --------------------------------------------------------

    def whoami(self) -> None:
        identity = self.server.auth.require_user(self.identity, "call whoami")
        self._send_json(
            {
                "type": "user",
                "id": identity.user,
                "name": identity.user,
                "fullname": identity.user,
                "isPro": False,
                "orgs": [],
                "auth": {"type": "access_token", "accessToken": {"displayName": "test token", "role": identity.role}},
            }
        )

    def create_repo(self) -> None:
        body = self._read_json()
        identity = self.server.auth.require_user(self.identity, "create a repository")
        repo = RepoId(body.get("type") or "model", body.get("organization") or identity.user, body.get("name"))
        self.server.auth.check_can_write(identity, repo.namespace, f"create a {repo.repo_type} repository")
        # huggingface_hub 1.x sends "visibility"; older clients send "private".
        visibility = body.get("visibility")
        if visibility not in (None, "public", "private"):
            raise BadRequest(f"Unsupported visibility {visibility!r}: use 'public' or 'private'")
        private = visibility == "private" if visibility is not None else bool(body.get("private", False))
        url = self._web_url(repo)
        try:
            self.server.store.create_repo(repo, owner=identity.user, private=private)
        except Conflict as err:
            raise Conflict(err.message, url=url) from None
        self._send_json({"url": url, "name": repo.id, "id": repo.id})

    def repo_info(self, repo: RepoId, revision: str | None) -> None:
        meta = self._readable(repo)
        commit = self.server.store.resolve(repo, revision or DEFAULT_BRANCH)
        with_blobs = self._flag("blobs")
        siblings = []
        for path, entry in sorted(commit.files.items()):
            sibling: dict = {"rfilename": path}
            if with_blobs:
                sibling.update(size=entry.size, blobId=entry.git_oid)
                if entry.lfs:
                    sibling["lfs"] = {
                        "sha256": entry.sha256,
                        "size": entry.size,
                        "pointerSize": len(lfs_pointer(entry.sha256, entry.size)),
                    }
            siblings.append(sibling)
        self._send_json(
            {
                "id": repo.id,
                "author": repo.namespace,
                "sha": commit.oid,
                "createdAt": meta["created_at"],
                "lastModified": commit.date,
                "private": meta["private"],
                "gated": False,
                "disabled": False,
                "downloads": 0,
                "likes": 0,
                "tags": [],
                "siblings": siblings,
            }
        )

    def list_refs(self, repo: RepoId) -> None:
        self._readable(repo)
        refs = self.server.store.refs(repo)

        def refs_of(kind: str, ref_dir: str) -> list[dict]:
            return [
                {"name": name, "ref": f"refs/{ref_dir}/{name}", "targetCommit": oid}
                for name, oid in sorted(refs[kind].items())
            ]

        branches, tags = refs_of("branches", "heads"), refs_of("tags", "tags")
        self._send_json({"branches": branches, "tags": tags, "converts": [], "pullRequests": []})

    # ---- reading files -------------------------------------------------------------------

    def list_tree(self, repo: RepoId, revision: str, path: str) -> None:
        self._readable(repo)
        commit = self.server.store.resolve(repo, revision)
        entries = self.server.store.list_tree(commit, path, recursive=self._flag("recursive"))
        items = [self._tree_item(commit, p, e) for p, e in entries]
        # Offset cursor in the Link header, the way the client follows the Hub's pagination.
        cursor = self._int_param("cursor", 0)
        limit = max(1, min(self._int_param("limit", TREE_PAGE_SIZE), TREE_PAGE_SIZE))
        headers = {}
        if cursor + limit < len(items):
            params = {k: v[0] for k, v in self.query.items() if k != "cursor"}
            params["cursor"] = str(cursor + limit)
            query = "&".join(f"{quote(k)}={quote(v)}" for k, v in params.items())
            headers["Link"] = f'<{self._base_url()}{urlsplit(self.path).path}?{query}>; rel="next"'
        self._send_json(items[cursor : cursor + limit], headers=headers)

    def paths_info(self, repo: RepoId, revision: str) -> None:
        self._readable(repo)
        commit = self.server.store.resolve(repo, revision)
        form = self._read_form()
        items = []
        for path in form.get("paths", []):
            path = path.strip("/")
            if path in commit.files:
                items.append(self._tree_item(commit, path, commit.files[path]))
            elif any(p.startswith(path + "/") for p in commit.files):
                items.append(self._tree_item(commit, path, None))
        self._send_json(items)

    def resolve_file(self, repo: RepoId, revision: str, path: str) -> None:
        self._readable(repo)
        commit = self.server.store.resolve(repo, revision)
        entry = commit.files.get(path)
        if entry is None:
            raise EntryNotFound(f"Entry not found: {path} at {commit.oid}", commit=commit.oid)
        headers = {
            "X-Repo-Commit": commit.oid,
            "ETag": f'"{entry.etag}"',
            "Accept-Ranges": "bytes",
            "Content-Type": "application/octet-stream",
        }
        start, end = 0, entry.size - 1
        status = 200
        byte_range = parse_range(self.headers.get("Range"), entry.size)
        if byte_range is not None:
            start, end = byte_range
            status = 206
            headers["Content-Range"] = f"bytes {start}-{end}/{entry.size}"
        length = max(0, end - start + 1)
        self.send_response(status)
        for key, value in headers.items():
            self.send_header(key, value)
        self.send_header("Content-Length", str(length))
        self.end_headers()
        if self.command == "GET":
            for block in self.server.store.iter_object(entry.sha256, start, length):
                self.wfile.write(block)

    # ---- writing: preupload, LFS, commit -------------------------------------------------

    def preupload(self, repo: RepoId, revision: str) -> None:
        self._writable(repo, "upload files")
        self._refuse_pull_requests()
        body = self._read_json()
        commit = self.server.store.resolve(repo, revision)
        files = body.get("files")
        if not isinstance(files, list):
            raise BadRequest("Expected a JSON body with a list under 'files'")
        answer = []
        for item in files:
            path = check_path(item.get("path"))
            sample = _b64decode(item.get("sample", ""), "sample")
            mode = self.server.store.upload_mode(commit, path, int(item.get("size", 0)), sample)
            info = {"path": path, "uploadMode": mode, "shouldIgnore": False}
            existing = commit.files.get(path)
            if existing is not None:
                info["oid"] = existing.preupload_oid
            answer.append(info)
        self._send_json({"files": answer, "commitOid": commit.oid})

    def lfs_batch(self, repo: RepoId) -> None:
        self._writable(repo, "upload LFS files")
        body = self._read_json()
        if body.get("operation") != "upload":
            raise NotImplementedByServer("This test server's LFS batch API supports the 'upload' operation only")
        answer = []
        for obj in body.get("objects") or []:
            oid, size = obj.get("oid"), obj.get("size")
            if not isinstance(oid, str) or not isinstance(size, int) or size < 0:
                raise BadRequest(f"Invalid LFS object {obj!r}")
            self.server.store.object_path(oid)  # validates the oid
            if self.server.store.has_object(oid, size):
                answer.append({"oid": oid, "size": size})  # no actions: already stored, nothing to send
                continue
            signature = self.server.auth.sign("upload", oid, str(size))
            answer.append(
                {
                    "oid": oid,
                    "size": size,
                    "authenticated": True,
                    "actions": {
                        "upload": {"href": f"{self._base_url()}/_lfs/upload/{oid}?size={size}&sig={signature}"},
                        "verify": {"href": f"{self._base_url()}/_lfs/verify/{oid}"},
                    },
                }
            )
        self._send_json(
            {"transfer": "basic", "objects": answer, "hash_algo": "sha256"},
            content_type="application/vnd.git-lfs+json",
        )

    def lfs_upload(self, oid: str) -> None:
        size = self._int_param("size", -1)
        self.server.auth.check_signature(self.query.get("sig", [""])[0], "upload", oid, str(size))
        self.server.store.receive_object(self._iter_body(limit=size), oid, size)
        self.server.faults.reached("lfs-upload")
        self._send_json({})

    def lfs_verify(self, oid: str) -> None:
        self.server.auth.require_user(self.identity, "verify an LFS upload")
        body = self._read_json()
        size = body.get("size")
        if body.get("oid") != oid or not isinstance(size, int) or not self.server.store.has_object(oid, size):
            raise NotFound(f"LFS object {oid} ({size} bytes) has not been uploaded")
        self._send_json({})

    def commit(self, repo: RepoId, branch: str) -> None:
        identity = self._writable(repo, "commit")
        self._refuse_pull_requests()
        store = self.server.store
        lines = [line for line in self._read_body(MAX_COMMIT_BODY).splitlines() if line.strip()]
        items = []
        for line in lines:
            try:
                items.append(json.loads(line))
            except json.JSONDecodeError as err:
                raise BadRequest(f"Commit payload is not NDJSON: {err}") from None
        if not items or items[0].get("key") != "header":
            raise BadRequest("A commit payload starts with a 'header' line")
        header = items[0].get("value") or {}
        if branch not in store.refs(repo)["branches"]:
            store.resolve(repo, branch)  # 404 RevisionNotFound when it is nothing at all
            raise BadRequest(f"Cannot commit to {branch!r}: commits go to a branch, and this is a tag or a commit")
        operations = [self._commit_operation(item) for item in items[1:]]
        new = store.commit(
            repo,
            branch,
            operations,
            title=header.get("summary") or "Commit",
            message=header.get("description") or "",
            author=identity.user,
            parent=header.get("parentCommit"),
            before_publish=lambda _commit: self.server.faults.reached("commit"),
        )
        self._send_json(
            {
                "success": True,
                "commitOid": new.oid,
                "commitUrl": f"{self._web_url(repo)}/commit/{new.oid}",
                "hookOutput": "",
                "pullRequestUrl": None,
            }
        )

    def _commit_operation(self, item: dict):
        key, value = item.get("key"), item.get("value") or {}
        store = self.server.store
        if key == "file":
            if value.get("encoding", "base64") != "base64":
                raise BadRequest("Inline files must be base64-encoded")
            content = _b64decode(value.get("content"), "content")
            return AddFile(check_path(value.get("path")), store.regular_entry(content))
        if key == "lfsFile":
            if value.get("algo", "sha256") != "sha256":
                raise BadRequest("LFS files are identified by sha256")
            oid = value.get("oid", "")
            size = value.get("size")
            if size is None and store.has_object(oid):
                size = store.object_path(oid).stat().st_size
            return AddFile(check_path(value.get("path")), store.lfs_entry(oid, int(size or 0)))
        if key == "deletedFile":
            return DeleteFile(check_path(value.get("path")))
        if key == "deletedFolder":
            return DeleteFolder(check_path(str(value.get("path", "")).rstrip("/")))
        raise BadRequest(f"Unsupported commit operation {key!r} (this test server does not copy files)")

    # ---- refs ----------------------------------------------------------------------------

    def create_tag(self, repo: RepoId, revision: str) -> None:
        self._writable(repo, "create a tag")
        body = self._read_json()
        self.server.store.create_tag(repo, body.get("tag"), revision)
        self._send_json({})

    def delete_tag(self, repo: RepoId, tag: str) -> None:
        self._writable(repo, "delete a tag")
        self.server.store.delete_tag(repo, tag)
        self._send_json({})

    def create_branch(self, repo: RepoId, branch: str) -> None:
        self._writable(repo, "create a branch")
        body = self._read_json()
        if body.get("emptyBranch"):
            raise NotImplementedByServer("Empty branches are not supported by this test server")
        self.server.store.create_branch(repo, branch, body.get("startingPoint"))
        self._send_json({})

    def delete_branch(self, repo: RepoId, branch: str) -> None:
        self._writable(repo, "delete a branch")
        self.server.store.delete_branch(repo, branch)
        self._send_json({})

    # ---- dataset cards -------------------------------------------------------------------

    def validate_yaml(self) -> None:
        """Check a README's YAML front matter parses to a mapping (the Hub checks much more)."""
        body = self._read_json()
        content = body.get("content")
        if not isinstance(content, str):
            raise BadRequest("Expected {'content': <README text>, 'repoType': ...}")
        problem = _front_matter_problem(content)
        if problem is None:
            self._send_json({"warnings": [], "errors": []})
        else:
            self._send_json({"errors": [{"message": problem}], "warnings": []}, status=400)

    # ---- helpers: permissions ------------------------------------------------------------

    def _readable(self, repo: RepoId) -> dict:
        meta = self.server.store.repo_meta(repo)
        self.server.auth.check_can_read(self.identity, meta)
        return meta

    def _writable(self, repo: RepoId, action: str) -> Identity:
        # Authentication first (401), then the namespace (403), then existence (404), like the Hub.
        identity = self.server.auth.check_can_write(self.identity, repo.namespace, action)
        self.server.store.repo_meta(repo)
        return identity

    def _refuse_pull_requests(self) -> None:
        if self._flag("create_pr"):
            raise NotImplementedByServer("Pull requests are not supported by this test server")

    # ---- helpers: Hub-shaped values ------------------------------------------------------

    def _web_url(self, repo: RepoId) -> str:
        return f"{self._base_url()}/{repo.url_prefix}{repo.id}"

    def _tree_item(self, commit: Commit, path: str, entry: FileEntry | None) -> dict:
        if entry is None:
            return {"type": "directory", "oid": self.server.store.folder_oid(commit, path), "size": 0, "path": path}
        item = {"type": "file", "oid": entry.git_oid, "size": entry.size, "path": path}
        if entry.lfs:
            item["lfs"] = {
                "oid": entry.sha256,
                "size": entry.size,
                "pointerSize": len(lfs_pointer(entry.sha256, entry.size)),
            }
        return item


def _b64decode(value, what: str) -> bytes:
    try:
        return base64.b64decode(value or "", validate=True)
    except (binascii.Error, TypeError, ValueError):
        raise BadRequest(f"Field {what!r} is not valid base64") from None


def _front_matter_problem(content: str) -> str | None:
    if not content.startswith("---"):
        return None  # no metadata block: the Hub only warns
    end = content.find("\n---", 3)
    if end < 0:
        return "The YAML metadata block at the top of README.md is not closed by a '---' line"
    try:
        import yaml
    except ImportError:  # the venv has PyYAML (a huggingface_hub dependency); stay usable without it
        return None
    try:
        data = yaml.safe_load(content[3:end])
    except yaml.YAMLError as err:
        return f"Invalid YAML in README.md metadata: {err}"
    if data is not None and not isinstance(data, dict):
        return "README.md metadata must be a YAML mapping"
    return None


def _write_port_file(path: Path, port: int) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(str(port))
    os.replace(tmp, path)  # the fixture never reads a half-written port number


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Hub-API test server on loopback, storing repositories on disk.")
    parser.add_argument("--root", required=True, type=Path, help="directory holding objects and repositories")
    parser.add_argument("--host", default="127.0.0.1", help="loopback address to bind (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=0, help="port to bind; 0 picks a free one (default)")
    parser.add_argument("--port-file", type=Path, help="write the bound port here once listening")
    parser.add_argument(
        "--token", action="append", default=[], metavar="USER=TOKEN[:read]", help="a user's token; repeatable"
    )
    parser.add_argument("--fail-at", metavar="EVENT:N", help="die at the N-th 'commit' or 'lfs-upload' (tests)")
    parser.add_argument("--verbose", action="store_true", help="log every request to stderr")
    args = parser.parse_args(argv)

    if args.host not in LOOPBACK_HOSTS:
        parser.error(f"--host must be a loopback address ({', '.join(LOOPBACK_HOSTS)}): this is a test server")
    try:
        auth = Auth.from_specs(args.token)
        faults = FaultPlan(args.fail_at)
    except HubError as err:
        parser.error(err.message)
    store = RepoStore(args.root)
    if args.host == "::1":
        HubHTTPServer.address_family = socket.AF_INET6
    server = HubHTTPServer((args.host, args.port), store, auth, faults, verbose=args.verbose)
    port = server.server_address[1]
    if args.port_file:
        _write_port_file(args.port_file, port)
    print(f"PORT={port}", flush=True)
    try:
        server.serve_forever(poll_interval=0.2)
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
