"""Repositories on disk: content-addressed objects, immutable commit records, and refs.

Layout under the server root:

    objects/<aa>/<sha256>                       file contents by sha256 (regular and LFS alike)
    objects/incoming/                           uploads being received, renamed in when verified
    repos/<type>/<ns>/<name>/repo.json          owner, visibility, creation time
    repos/<type>/<ns>/<name>/commits/<oid>.json one record per commit: parents, message, file table
    repos/<type>/<ns>/<name>/refs.json          {"branches": {name: oid}, "tags": {name: oid}}

Why this shape: a commit becomes visible only when refs.json is atomically replaced with a
version whose branch points at it. Objects and the commit record are written first, so a server
that dies anywhere in a commit leaves either the old refs or the new ones, never a commit with
missing files. A commit record that was written but never published is unreachable from any ref
and is not served, not even by its oid.

Objects are shared by all repositories (the Hub scopes LFS objects per repository; a test
server need not). Each commit stores its whole file table (path -> object) rather than a diff: repos in tests are
small, and a snapshot per commit keeps reads trivial. Nothing here speaks HTTP.
"""

from __future__ import annotations

import fnmatch
import hashlib
import json
import os
import re
import secrets
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from .errors import (
    BadRequest,
    Conflict,
    EntryNotFound,
    PayloadTooLarge,
    PreconditionFailed,
    RepoNotFound,
    RevisionNotFound,
)

REPO_TYPES = ("model", "dataset", "space")
DEFAULT_BRANCH = "main"

# The Hub stores anything above 10 MB in LFS, and binary content always.
MAX_REGULAR_FILE_SIZE = 10 * 1024 * 1024

# What a new repository starts with, like the Hub's initial commit: binary formats go to LFS.
DEFAULT_GITATTRIBUTES = "".join(
    f"{pattern} filter=lfs diff=lfs merge=lfs -text\n"
    for pattern in (
        "*.7z", "*.arrow", "*.bin", "*.ckpt", "*.gz", "*.h5", "*.jpeg", "*.jpg", "*.mp4",
        "*.msgpack", "*.npy", "*.npz", "*.onnx", "*.parquet", "*.pkl", "*.png", "*.pt", "*.pth",
        "*.safetensors", "*.tar", "*.tiff", "*.wav", "*.webp", "*.zip",
    )
).encode()

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]{0,95}$")
_REF_RE = re.compile(r"^[A-Za-z0-9._-]+(/[A-Za-z0-9._-]+)*$")
_OID_RE = re.compile(r"^[0-9a-f]{40}$")
_SHA256_RE = re.compile(r"^[0-9a-f]{64}$")
_COPY_BLOCK = 1024 * 1024


def git_blob_oid(data: bytes) -> str:
    """The git object id of a blob: what the Hub reports as a regular file's `oid`/ETag."""
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


def lfs_pointer(sha256: str, size: int) -> bytes:
    """The git-lfs pointer file git would store in place of an LFS file."""
    return f"version https://git-lfs.github.com/spec/v1\noid sha256:{sha256}\nsize {size}\n".encode()


def utc_now() -> str:
    """The timestamp format the client parses (`%Y-%m-%dT%H:%M:%S.%fZ`)."""
    now = time.time()
    return time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(now)) + f".{int(now * 1000) % 1000:03d}Z"


def check_name(kind: str, value: str) -> str:
    # Names become directory names under repos/: the pattern also rules out path traversal.
    if not isinstance(value, str) or not _NAME_RE.match(value) or ".." in value or value.endswith((".git", ".")):
        raise BadRequest(f"Invalid {kind} {value!r}: use letters, digits, '-', '_' and '.' (max 96 characters)")
    return value


def check_ref_name(value: str) -> str:
    if not isinstance(value, str) or len(value) > 200 or not _REF_RE.match(value) or ".." in value:
        raise BadRequest(f"Invalid branch or tag name {value!r}")
    return value


def check_path(path: str) -> str:
    """A path inside a repository. Paths are keys of the file table, never filesystem paths."""
    if not isinstance(path, str) or not path or len(path) > 1000 or "\\" in path or "\0" in path:
        raise BadRequest(f"Invalid path in repo {path!r}")
    parts = path.split("/")
    if any(part in ("", ".", "..") for part in parts) or parts[0] == ".git":
        raise BadRequest(f"Invalid path in repo {path!r}")
    return path


@dataclass(frozen=True)
class RepoId:
    repo_type: str
    namespace: str
    name: str

    def __post_init__(self):
        if self.repo_type not in REPO_TYPES:
            raise BadRequest(f"Invalid repo type {self.repo_type!r}; expected one of {REPO_TYPES}")
        check_name("namespace", self.namespace)
        check_name("repository name", self.name)

    @property
    def id(self) -> str:
        return f"{self.namespace}/{self.name}"

    @property
    def url_prefix(self) -> str:
        """How web and resolve URLs start: models have no prefix, datasets `datasets/`, ..."""
        return "" if self.repo_type == "model" else f"{self.repo_type}s/"


@dataclass(frozen=True)
class FileEntry:
    sha256: str
    size: int
    lfs: bool
    git_oid: str  # blob id of the content (regular) or of the LFS pointer (LFS), as git and the Hub do

    @property
    def etag(self) -> str:
        """What the Hub sends as ETag: sha256 for LFS files, the git blob id otherwise."""
        return self.sha256 if self.lfs else self.git_oid

    @property
    def preupload_oid(self) -> str:
        # The client compares this to its local oid to skip unchanged files: sha256 for LFS, git oid otherwise.
        return self.sha256 if self.lfs else self.git_oid

    def to_json(self) -> dict:
        return {"sha256": self.sha256, "size": self.size, "lfs": self.lfs, "git_oid": self.git_oid}

    @classmethod
    def from_json(cls, data: dict) -> FileEntry:
        return cls(sha256=data["sha256"], size=int(data["size"]), lfs=bool(data["lfs"]), git_oid=data["git_oid"])


@dataclass(frozen=True)
class Commit:
    oid: str
    parents: tuple[str, ...]
    title: str
    message: str
    author: str
    date: str
    files: dict[str, FileEntry]


@dataclass(frozen=True)
class AddFile:
    path: str
    entry: FileEntry


@dataclass(frozen=True)
class DeleteFile:
    path: str


@dataclass(frozen=True)
class DeleteFolder:
    path: str


CommitOperation = AddFile | DeleteFile | DeleteFolder


class RepoStore:
    """All repositories of one server, on disk under `root`. Safe to use from many threads."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self._objects = self.root / "objects"
        self._incoming = self._objects / "incoming"
        self._repos = self.root / "repos"
        for directory in (self._objects, self._incoming, self._repos):
            directory.mkdir(parents=True, exist_ok=True)
        # One lock serialises every change of refs and repos: commits are rare and small here.
        self._lock = threading.RLock()
        self._commit_cache: dict[tuple[str, str], Commit] = {}

    # ---- objects -------------------------------------------------------------------------

    def object_path(self, sha256: str) -> Path:
        if not _SHA256_RE.match(sha256):
            raise BadRequest(f"Invalid sha256 {sha256!r}")
        return self._objects / sha256[:2] / sha256

    def has_object(self, sha256: str, size: int | None = None) -> bool:
        path = self.object_path(sha256)
        return path.is_file() and (size is None or path.stat().st_size == size)

    def put_bytes(self, data: bytes) -> str:
        sha256 = hashlib.sha256(data).hexdigest()
        if not self.has_object(sha256, len(data)):
            self.receive_object(iter([data]), sha256, len(data))
        return sha256

    def receive_object(self, chunks: Iterable[bytes], sha256: str, size: int) -> None:
        """Store an upload, but only if its content really has this sha256 and size."""
        final = self.object_path(sha256)
        tmp = self._incoming / f"{sha256}.{secrets.token_hex(6)}"
        digest = hashlib.sha256()
        received = 0
        try:
            with open(tmp, "wb") as out:
                for chunk in chunks:
                    received += len(chunk)
                    if received > size:
                        raise PayloadTooLarge(f"Upload of {sha256} is larger than the announced {size} bytes")
                    digest.update(chunk)
                    out.write(chunk)
            if received != size or digest.hexdigest() != sha256:
                raise BadRequest(
                    f"Upload does not match its announced object: expected sha256 {sha256} and {size} bytes, "
                    f"got {digest.hexdigest()} and {received} bytes"
                )
            final.parent.mkdir(parents=True, exist_ok=True)
            os.replace(tmp, final)
        finally:
            tmp.unlink(missing_ok=True)

    def read_object(self, sha256: str) -> bytes:
        return self.object_path(sha256).read_bytes()

    def iter_object(self, sha256: str, start: int, length: int) -> Iterator[bytes]:
        with open(self.object_path(sha256), "rb") as f:
            f.seek(start)
            remaining = length
            while remaining > 0:
                block = f.read(min(_COPY_BLOCK, remaining))
                if not block:
                    return
                remaining -= len(block)
                yield block

    def regular_entry(self, data: bytes) -> FileEntry:
        """Store content committed inline (a regular, non-LFS file)."""
        sha256 = self.put_bytes(data)
        return FileEntry(sha256=sha256, size=len(data), lfs=False, git_oid=git_blob_oid(data))

    def lfs_entry(self, sha256: str, size: int) -> FileEntry:
        """Reference content uploaded earlier through the LFS batch API."""
        if not self.has_object(sha256, size):
            raise BadRequest(
                f"LFS object {sha256} ({size} bytes) was never uploaded: upload it through the LFS batch API first"
            )
        return FileEntry(sha256=sha256, size=size, lfs=True, git_oid=git_blob_oid(lfs_pointer(sha256, size)))

    # ---- repositories --------------------------------------------------------------------

    def _repo_dir(self, repo: RepoId) -> Path:
        return self._repos / repo.repo_type / repo.namespace / repo.name

    def repo_meta(self, repo: RepoId) -> dict:
        path = self._repo_dir(repo) / "repo.json"
        if not path.is_file():
            raise RepoNotFound(f"Repository {repo.repo_type} {repo.id} not found")
        return json.loads(path.read_text())

    def create_repo(self, repo: RepoId, owner: str, private: bool) -> Commit:
        with self._lock:
            directory = self._repo_dir(repo)
            if (directory / "repo.json").is_file():
                raise Conflict(f"You already created this {repo.repo_type} repo: {repo.id}")
            (directory / "commits").mkdir(parents=True, exist_ok=True)
            initial = self._write_commit(
                repo,
                parents=(),
                files={".gitattributes": self.regular_entry(DEFAULT_GITATTRIBUTES)},
                title="initial commit",
                message="",
                author=owner,
            )
            self._write_json(directory / "refs.json", {"branches": {DEFAULT_BRANCH: initial.oid}, "tags": {}})
            # repo.json last: a repository exists only once it has its refs.
            self._write_json(
                directory / "repo.json",
                {"id": repo.id, "type": repo.repo_type, "owner": owner, "private": private, "created_at": utc_now()},
            )
            return initial

    # ---- refs and commits ----------------------------------------------------------------

    def refs(self, repo: RepoId) -> dict[str, dict[str, str]]:
        self.repo_meta(repo)
        with self._lock:
            return json.loads((self._repo_dir(repo) / "refs.json").read_text())

    def get_commit(self, repo: RepoId, oid: str) -> Commit:
        key = (str(self._repo_dir(repo)), oid)
        cached = self._commit_cache.get(key)
        if cached is not None:
            return cached
        path = self._repo_dir(repo) / "commits" / f"{oid}.json"
        if not _OID_RE.match(oid) or not path.is_file():
            raise RevisionNotFound(f"Invalid rev id: {oid}")
        data = json.loads(path.read_text())
        commit = Commit(
            oid=oid,
            parents=tuple(data["parents"]),
            title=data["title"],
            message=data["message"],
            author=data["author"],
            date=data["date"],
            files={p: FileEntry.from_json(e) for p, e in data["files"].items()},
        )
        self._commit_cache[key] = commit  # commits are immutable: caching never goes stale
        return commit

    def resolve(self, repo: RepoId, revision: str) -> Commit:
        """A branch, a tag, or the oid of a published commit -> that commit."""
        refs = self.refs(repo)
        oid = refs["branches"].get(revision) or refs["tags"].get(revision)
        if oid is None and _OID_RE.match(revision) and revision in self._reachable(repo, refs):
            oid = revision
        if oid is None:
            raise RevisionNotFound(f"Invalid rev id: {revision}")
        return self.get_commit(repo, oid)

    def _reachable(self, repo: RepoId, refs: dict) -> set[str]:
        """Every commit some branch or tag leads to; bounded by the number of commit records."""
        limit = sum(1 for _ in (self._repo_dir(repo) / "commits").iterdir()) + 1
        seen: set[str] = set()
        todo = list(refs["branches"].values()) + list(refs["tags"].values())
        while todo and len(seen) <= limit:
            oid = todo.pop()
            if oid in seen:
                continue
            seen.add(oid)
            todo.extend(self.get_commit(repo, oid).parents)
        return seen

    def branch_head(self, repo: RepoId, branch: str) -> Commit:
        oid = self.refs(repo)["branches"].get(branch)
        if oid is None:
            raise RevisionNotFound(f"Invalid rev id: {branch} (commits go to a branch; this one does not exist)")
        return self.get_commit(repo, oid)

    def commit(
        self,
        repo: RepoId,
        branch: str,
        operations: list[CommitOperation],
        *,
        title: str,
        message: str,
        author: str,
        parent: str | None = None,
        before_publish: Callable[[Commit], None] | None = None,
    ) -> Commit:
        """Apply operations on top of a branch and publish the result by moving the branch.

        `before_publish` runs after the commit record is on disk and before the branch moves:
        the fault-injection hook uses it to die at the worst possible moment.
        """
        with self._lock:
            head = self.branch_head(repo, branch)
            if parent is not None and not head.oid.startswith(parent):
                raise PreconditionFailed(f"Parent commit {parent} is not the head of {branch} ({head.oid})")
            files = dict(head.files)
            for op in operations:
                if isinstance(op, AddFile):
                    files[check_path(op.path)] = op.entry
                elif isinstance(op, DeleteFile):
                    if files.pop(op.path, None) is None:
                        raise EntryNotFound(f"A file with this name doesn't exist: {op.path}", commit=head.oid)
                else:
                    prefix = op.path.rstrip("/") + "/"
                    doomed = [p for p in files if p.startswith(prefix)]
                    if not doomed:
                        raise EntryNotFound(f"A folder with this name doesn't exist: {op.path}", commit=head.oid)
                    for p in doomed:
                        del files[p]
            new = self._write_commit(
                repo, parents=(head.oid,), files=files, title=title, message=message, author=author
            )
            if before_publish is not None:
                before_publish(new)
            self._update_refs(repo, lambda refs: refs["branches"].__setitem__(branch, new.oid))
            return new

    def create_tag(self, repo: RepoId, tag: str, revision: str) -> Commit:
        check_ref_name(tag)
        with self._lock:
            target = self.resolve(repo, revision)
            if tag in self.refs(repo)["tags"]:
                raise Conflict(f"Tag {tag} already exists")
            self._update_refs(repo, lambda refs: refs["tags"].__setitem__(tag, target.oid))
            return target

    def delete_tag(self, repo: RepoId, tag: str) -> None:
        with self._lock:
            if tag not in self.refs(repo)["tags"]:
                raise RevisionNotFound(f"Tag {tag} does not exist")
            self._update_refs(repo, lambda refs: refs["tags"].pop(tag))

    def create_branch(self, repo: RepoId, branch: str, revision: str | None) -> Commit:
        check_ref_name(branch)
        with self._lock:
            target = self.resolve(repo, revision or DEFAULT_BRANCH)
            if branch in self.refs(repo)["branches"]:
                raise Conflict(f"Branch {branch} already exists")
            self._update_refs(repo, lambda refs: refs["branches"].__setitem__(branch, target.oid))
            return target

    def delete_branch(self, repo: RepoId, branch: str) -> None:
        with self._lock:
            if branch == DEFAULT_BRANCH:
                raise BadRequest(f"The default branch {DEFAULT_BRANCH} cannot be deleted")
            if branch not in self.refs(repo)["branches"]:
                raise RevisionNotFound(f"Branch {branch} does not exist")
            self._update_refs(repo, lambda refs: refs["branches"].pop(branch))

    # ---- reading trees -------------------------------------------------------------------

    @staticmethod
    def list_tree(commit: Commit, path: str, recursive: bool) -> list[tuple[str, FileEntry | None]]:
        """Entries under `path` ('' for the root): (path, entry) for files, (path, None) for folders."""
        prefix = path.strip("/") + "/" if path.strip("/") else ""
        if prefix and not any(p.startswith(prefix) for p in commit.files):
            raise EntryNotFound(f"Folder {path} not found", commit=commit.oid)
        folders: set[str] = set()
        entries: list[tuple[str, FileEntry | None]] = []
        for file_path in sorted(commit.files):
            if not file_path.startswith(prefix):
                continue
            rest = file_path[len(prefix) :].split("/")
            # Folders between `path` and the file: all of them when recursive, only the first otherwise.
            for depth in range(1, len(rest) if recursive else min(len(rest), 2)):
                folders.add(prefix + "/".join(rest[:depth]))
            if recursive or len(rest) == 1:
                entries.append((file_path, commit.files[file_path]))
        entries.extend((folder, None) for folder in folders)
        return sorted(entries, key=lambda item: item[0])

    @staticmethod
    def folder_oid(commit: Commit, folder: str) -> str:
        """A stable id for a folder at a commit (the Hub reports git tree ids; any stable hash will do)."""
        prefix = folder + "/"
        listing = "".join(f"{p}\0{e.git_oid}\n" for p, e in sorted(commit.files.items()) if p.startswith(prefix))
        return hashlib.sha1(listing.encode()).hexdigest()

    def upload_mode(self, commit: Commit, path: str, size: int, sample: bytes) -> str:
        """'lfs' or 'regular', decided like the Hub: .gitattributes patterns, binary content, size."""
        if size > MAX_REGULAR_FILE_SIZE or b"\0" in sample:
            return "lfs"
        attributes = commit.files.get(".gitattributes")
        if attributes is not None:
            name = path.rsplit("/", 1)[-1]
            for line in self.read_object(attributes.sha256).decode(errors="replace").splitlines():
                fields = line.split()
                if len(fields) >= 2 and "filter=lfs" in fields[1:]:
                    pattern = fields[0]
                    if fnmatch.fnmatchcase(path if "/" in pattern else name, pattern):
                        return "lfs"
        return "regular"

    # ---- internals -----------------------------------------------------------------------

    def _write_commit(self, repo: RepoId, *, parents, files: dict[str, FileEntry], title, message, author) -> Commit:
        record = {
            "parents": list(parents),
            "title": title,
            "message": message,
            "author": author,
            "date": utc_now(),
            "files": {p: e.to_json() for p, e in sorted(files.items())},
        }
        oid = hashlib.sha1(json.dumps(record, sort_keys=True).encode()).hexdigest()
        self._write_json(self._repo_dir(repo) / "commits" / f"{oid}.json", record)
        return self.get_commit(repo, oid)

    def _update_refs(self, repo: RepoId, change: Callable[[dict], object]) -> None:
        path = self._repo_dir(repo) / "refs.json"
        refs = json.loads(path.read_text())
        change(refs)
        self._write_json(path, refs)

    @staticmethod
    def _write_json(path: Path, data: dict) -> None:
        # Write-then-rename: readers see the old file or the new one, never a partial one.
        tmp = path.with_name(f".{path.name}.{secrets.token_hex(6)}.tmp")
        tmp.write_text(json.dumps(data, indent=1, sort_keys=True))
        os.replace(tmp, path)
