"""Push and pull LeRobot datasets to the Hugging Face Hub or any server speaking its API.

This module is the one place in the plugin that talks to a hub. It uses the real clients,
``LeRobotDataset.push_to_hub()`` and ``LeRobotDataset(repo_id, root=..., revision=...)``, and adds
what they lack for self-hosted servers and for failure handling:

- The server is chosen per call (``endpoint=``) or by ``HF_ENDPOINT``, read when the call is
  made. ``huggingface_hub`` reads ``HF_ENDPOINT`` once, at import, and LeRobot never passes an
  endpoint, so :func:`hub_session` points the client's defaults at the chosen server for the
  duration of a call and restores them afterwards.
- Quirks of ``huggingface_hub`` (1.x) against a self-hosted server, handled in :func:`hub_session`:
  Xet uploads are switched off (self-hosted servers speak LFS; ``HF_HUB_DISABLE_XET`` is also
  read only at import), and the dataset card is validated by the chosen server instead of by
  the hard-coded public address ``RepoCard.validate()`` posts to.
- A token can be passed per call (LeRobot's ``push_to_hub()`` takes none; the client reads
  ``HF_TOKEN`` at each request, so the session sets it).
- Errors become :class:`HubError` subclasses naming the repo, the server and what to do:
  a refused token (401), a forbidden namespace (403), a missing repo or version tag, a lost
  connection.
- A re-push deletes the files of the previous version that the new one no longer has (LeRobot's
  push only adds files, and LeRobot loads every data file it finds), before the tag moves.
- A pull is never half-applied: it pins the tag to one commit (a concurrent push cannot mix two
  versions), downloads into a hidden staging directory next to ``root``, checks every file
  against the server's checksums, and only then moves the directory into place. Together with a
  server that publishes a commit atomically and a push that moves the version tag last, no
  half-written dataset is ever loaded as valid.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import shutil
import tempfile
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
from huggingface_hub import CommitOperationDelete, HfApi, constants, get_token
from huggingface_hub import hf_api as _hf_api_module
from huggingface_hub.errors import HfHubHTTPError, RepositoryNotFoundError, RevisionNotFoundError
from huggingface_hub.repocard import RepoCard
from huggingface_hub.utils import get_session, hf_raise_for_status
from lerobot.datasets.dataset_metadata import CODEBASE_VERSION
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.datasets.utils import CompatibilityError, get_safe_version, is_valid_version
from lerobot.utils.constants import HF_LEROBOT_HOME

__all__ = [
    "CODEBASE_VERSION",
    "HubAuthenticationError",
    "HubConnectionError",
    "HubError",
    "HubIntegrityError",
    "HubNotFoundError",
    "HubPermissionError",
    "PushResult",
    "hub_session",
    "is_self_hosted",
    "pull_dataset",
    "push_dataset",
    "resolve_endpoint",
    "validate_repo_id",
]

# The Hub and its staging twin speak Xet and validate cards themselves; any other server is self-hosted.
PUBLIC_ENDPOINTS = ("https://huggingface.co", "https://hub-ci.huggingface.co")
_NAME_PART = re.compile(r"^[A-Za-z0-9_](?:[A-Za-z0-9._-]{0,94}[A-Za-z0-9_])?$")  # the Hub's rule
_COMMIT_RE = re.compile(r"^[0-9a-f]{40}$")
_CAUSE_DEPTH = 20  # how far down an exception chain to look for the HTTP or network error

# hub_session changes process-wide client settings: one session at a time in this process.
_SESSION_LOCK = threading.RLock()


# ---- errors -----------------------------------------------------------------------------


class HubError(RuntimeError):
    """A push or pull failed; the message says what went wrong and what to do."""

    def __init__(self, message: str, *, repo_id: str | None = None, endpoint: str | None = None):
        super().__init__(message)
        self.repo_id = repo_id
        self.endpoint = endpoint


class HubAuthenticationError(HubError, PermissionError):
    """The server refused the token, or a write was attempted without one (401)."""


class HubPermissionError(HubError, PermissionError):
    """The token is valid but may not do this, e.g. write to another user's namespace (403)."""


class HubNotFoundError(HubError, LookupError):
    """The repository, or the requested branch or tag, does not exist (or is private to someone else)."""


class HubConnectionError(HubError, ConnectionError):
    """The server could not be reached, or the connection broke in the middle of a request."""


class HubIntegrityError(HubError):
    """Downloaded files do not match the checksums the server lists for that commit."""


# ---- inputs -----------------------------------------------------------------------------


def validate_repo_id(repo_id: str) -> str:
    """Check that `repo_id` is 'namespace/name' as the Hub requires; raise ValueError naming the fix."""
    example = "e.g. 'your-username/mila_panda_demos'"
    if not isinstance(repo_id, str) or repo_id.count("/") != 1:
        raise ValueError(
            f"Invalid repo id {repo_id!r}: a dataset repo id is 'namespace/name', your user or organisation "
            f"name, one slash, then the dataset name ({example})."
        )
    for part, what in zip(repo_id.split("/"), ("namespace", "name"), strict=True):
        if not _NAME_PART.match(part) or "--" in part or ".." in part:
            raise ValueError(
                f"Invalid repo id {repo_id!r}: the {what} {part!r} must be 1-96 letters, digits, '-', '_' or '.', "
                f"start and end with a letter, digit or '_', and not contain '--' or '..' ({example})."
            )
    if repo_id.endswith(".git"):
        raise ValueError(f"Invalid repo id {repo_id!r}: drop the '.git' suffix ({example}).")
    return repo_id


def resolve_endpoint(endpoint: str | None = None) -> str:
    """The server to talk to: `endpoint`, else `HF_ENDPOINT` as set now, else the client's default."""
    chosen = (endpoint or os.environ.get("HF_ENDPOINT") or constants.ENDPOINT).strip().rstrip("/")
    if not chosen.startswith(("http://", "https://")):
        raise ValueError(
            f"Invalid hub endpoint {chosen!r}: give the server's base URL, such as https://huggingface.co "
            "or http://127.0.0.1:8080 (argument endpoint= or the HF_ENDPOINT environment variable)."
        )
    return chosen


def is_self_hosted(endpoint: str) -> bool:
    return endpoint.rstrip("/") not in PUBLIC_ENDPOINTS


# ---- the client session: endpoint, token and self-hosted quirks -------------------------


@contextlib.contextmanager
def hub_session(endpoint: str | None = None, token: str | None = None) -> Iterator[HfApi]:
    """Point huggingface_hub (and so LeRobot) at `endpoint` with `token` for the block's duration.

    Yields an ``HfApi`` bound to that server and token. Everything changed is restored on exit.
    The settings are process-wide: other threads using huggingface_hub meanwhile see them too.
    """
    endpoint = resolve_endpoint(endpoint)
    if constants.HF_HUB_OFFLINE:
        raise HubError(
            f"Cannot reach {endpoint}: HF_HUB_OFFLINE=1 is set, which blocks every request of huggingface_hub. "
            "Unset HF_HUB_OFFLINE (it is read when huggingface_hub is imported) to push or pull.",
            endpoint=endpoint,
        )
    with _SESSION_LOCK, contextlib.ExitStack() as restore:
        # LeRobot calls HfApi() and snapshot_download() without an endpoint: they read these two
        # constants at call time. Both are frozen from HF_ENDPOINT when huggingface_hub is imported.
        _set_attr(restore, constants, "ENDPOINT", endpoint)
        url_template = endpoint + "/{repo_id}/resolve/{revision}/{filename}"
        _set_attr(restore, constants, "HUGGINGFACE_CO_URL_TEMPLATE", url_template)
        # DatasetCard.push_to_hub() uploads through huggingface_hub.upload_file, a method of a
        # module-level HfApi built at import time, whose endpoint is therefore frozen as well.
        _set_attr(restore, _hf_api_module.api, "endpoint", endpoint)
        if is_self_hosted(endpoint):
            # huggingface_hub >= 1.20 uploads only through Xet when hf_xet is installed; servers
            # other than huggingface.co speak LFS. The flag is read at import, so set the constant.
            _set_attr(restore, constants, "HF_HUB_DISABLE_XET", True)
            _set_env(restore, "HF_HUB_DISABLE_XET", "1")
            # RepoCard.validate() posts to https://huggingface.co/api/validate-yaml whatever the
            # endpoint, which fails offline and leaks the card to the public Hub otherwise.
            _set_attr(restore, RepoCard, "validate", _card_validator(endpoint))
        if token is not None:
            # LeRobot's push_to_hub() takes no token; the client reads HF_TOKEN at every request.
            _set_env(restore, "HF_TOKEN", token)
        yield HfApi(endpoint=endpoint, token=token)


def _set_attr(stack: contextlib.ExitStack, obj, name: str, value) -> None:
    old = getattr(obj, name)
    setattr(obj, name, value)
    stack.callback(setattr, obj, name, old)


def _set_env(stack: contextlib.ExitStack, name: str, value: str) -> None:
    old = os.environ.get(name)
    os.environ[name] = value
    stack.callback(lambda: os.environ.pop(name, None) if old is None else os.environ.__setitem__(name, old))


def _card_validator(endpoint: str):
    """RepoCard.validate, sending the same request to `endpoint` instead of the public Hub."""

    def validate(card: RepoCard, repo_type: str | None = None) -> None:
        body = {"repoType": repo_type or card.repo_type, "content": str(card)}
        response = get_session().post(f"{endpoint}/api/validate-yaml", json=body, headers={"Accept": "text/plain"})
        if response.status_code == 404:
            return  # this server does not validate cards; the commit itself still succeeds or fails
        if response.status_code == 400:
            raise ValueError(response.text)
        hf_raise_for_status(response)

    return validate


# ---- push -------------------------------------------------------------------------------


@dataclass(frozen=True)
class PushResult:
    repo_id: str
    endpoint: str
    commit: str  # the commit the tag (or, without a tag, the main branch) points at
    tag: str | None

    @property
    def url(self) -> str:
        return f"{self.endpoint}/datasets/{self.repo_id}"

    def __str__(self) -> str:
        where = f"tag {self.tag}" if self.tag else "branch main"
        return f"Pushed {self.repo_id} to {self.endpoint}: {where} -> commit {self.commit[:12]}"


def push_dataset(
    dataset: LeRobotDataset | str | Path,
    repo_id: str | None = None,
    *,
    endpoint: str | None = None,
    token: str | None = None,
    private: bool = False,
    tag: str | None = CODEBASE_VERSION,
    push_videos: bool = True,
    card_kwargs: dict | None = None,
) -> PushResult:
    """Push a finalized dataset (an object, or its root directory) with ``LeRobotDataset.push_to_hub()``.

    `repo_id` defaults to the dataset's own. Files of an earlier version that this dataset no
    longer has are deleted from the repository. `tag` (LeRobot's codebase version by default,
    which is what ``LeRobotDataset(repo_id)`` looks for) moves only after all of that, so readers
    of the tag never see a partial push. A failed push can simply be run again: files the
    server already has are not sent twice. `card_kwargs` go to LeRobot's dataset card template
    (``create_lerobot_dataset_card``), e.g. ``{"dataset_description": "..."}``.
    """
    ds = _dataset_to_push(dataset, repo_id)
    repo_id = validate_repo_id(ds.repo_id)
    endpoint = resolve_endpoint(endpoint)
    with hub_session(endpoint, token) as api:
        token_sent = _token_sent(token)
        try:
            # LeRobot's push: create the repo, upload the folder, push the dataset card.
            ds.push_to_hub(private=private, tag_version=False, push_videos=push_videos, **(card_kwargs or {}))
            _delete_stale_files(api, repo_id, Path(ds.root), push_videos)
            if tag is not None:
                # As LeRobot's push_to_hub(tag_version=True) does, and last.
                with contextlib.suppress(RevisionNotFoundError):
                    api.delete_tag(repo_id, tag=tag, repo_type="dataset")
                api.create_tag(repo_id, tag=tag, repo_type="dataset")
            refs = api.list_repo_refs(repo_id, repo_type="dataset")
        except Exception as err:
            _raise_translated(err, "pushing", repo_id, endpoint, token_sent, tag)
    targets = {ref.name: ref.target_commit for ref in refs.branches}
    if tag is not None:
        targets.update({ref.name: ref.target_commit for ref in refs.tags})
    return PushResult(repo_id=repo_id, endpoint=endpoint, commit=targets[tag or "main"], tag=tag)


def _delete_stale_files(api: HfApi, repo_id: str, root: Path, push_videos: bool) -> None:
    """Delete remote dataset files the local dataset does not have, in one commit.

    push_to_hub() only adds and overwrites. A re-push with fewer data or video files (e.g. a
    smaller re-collection) would leave the old ones, and LeRobot loads every data/*/*.parquet
    it finds: the pulled dataset would mix two versions.
    """
    prefixes = ("data/", "meta/") + (("videos/",) if push_videos else ())
    local = {path.relative_to(root).as_posix() for path in root.rglob("*") if path.is_file()}
    stale = sorted(
        path
        for path in api.list_repo_files(repo_id, repo_type="dataset")
        if path.startswith(prefixes) and path not in local
    )
    if stale:
        api.create_commit(
            repo_id,
            repo_type="dataset",
            operations=[CommitOperationDelete(path_in_repo=path) for path in stale],
            commit_message=f"Delete {len(stale)} file(s) the pushed dataset no longer has",
        )


def _dataset_to_push(dataset: LeRobotDataset | str | Path, repo_id: str | None) -> LeRobotDataset:
    if isinstance(dataset, LeRobotDataset):
        if dataset.writer is not None and not getattr(dataset, "_is_finalized", True):
            raise ValueError(
                f"Dataset {dataset.repo_id!r} is still being written: call dataset.finalize() before pushing it."
            )
        if repo_id is None or repo_id == dataset.repo_id:
            return dataset
        root = Path(dataset.root)
    else:
        root = Path(dataset)
        if repo_id is None:
            raise ValueError(
                f"Pushing the dataset at {root} needs a repo id: push_dataset({str(root)!r}, 'namespace/name')."
            )
    validate_repo_id(repo_id)
    # Opening an incomplete root would make LeRobot download the missing files: refuse instead.
    if not (root / "meta" / "info.json").is_file() or not any((root / "data").glob("*/*.parquet")):
        raise FileNotFoundError(
            f"No finalized LeRobot dataset at {root} (meta/info.json and data/*/*.parquet are needed): "
            "record it with LeRobotDataset.create(...), save_episode() and finalize() first."
        )
    return LeRobotDataset(repo_id, root=root)


# ---- pull -------------------------------------------------------------------------------


def pull_dataset(
    repo_id: str,
    root: str | Path | None = None,
    *,
    revision: str = CODEBASE_VERSION,
    endpoint: str | None = None,
    token: str | None = None,
    overwrite: bool = False,
    **dataset_kwargs,
) -> LeRobotDataset:
    """Download a whole dataset at `revision` into `root` and open it with ``LeRobotDataset``.

    `revision` is a version tag (default: LeRobot's codebase version; the latest compatible one
    is picked as LeRobot does), a branch or a commit. `root` defaults to
    ``$HF_LEROBOT_HOME/<repo_id>`` and must be empty or absent unless `overwrite` is set.
    `dataset_kwargs` (``delta_timestamps``, ``video_backend``, ...) go to the returned dataset.
    On any failure nothing is left at `root`; an existing dataset there is kept.
    """
    repo_id = validate_repo_id(repo_id)
    root = Path(root) if root is not None else HF_LEROBOT_HOME / repo_id
    if root.exists() and (not root.is_dir() or any(root.iterdir())) and not overwrite:
        raise FileExistsError(
            f"{root} is not empty: pull into an empty or new directory, pass overwrite=True to replace it, "
            f"or open what is there without the network with LeRobotDataset({repo_id!r}, root={str(root)!r})."
        )
    endpoint = resolve_endpoint(endpoint)
    root.parent.mkdir(parents=True, exist_ok=True)
    # Hidden, next to root (same filesystem: the final move is one rename), never at root itself.
    staging = Path(tempfile.mkdtemp(prefix=f".{root.name}.partial-", dir=root.parent))
    try:
        with hub_session(endpoint, token) as api:
            token_sent = _token_sent(token)
            try:
                commit = _resolve_commit(api, repo_id, revision, endpoint, token)
                token_kwargs = {} if token is None else {"token": token}
                # Pinned to one commit: LeRobot downloads meta/ and the data in separate calls,
                # and a tag moved by a concurrent push in between would mix two versions.
                LeRobotDataset(repo_id, root=staging, revision=commit, **token_kwargs)
                report = api.verify_repo_checksums(repo_id, repo_type="dataset", revision=commit, local_dir=staging)
            except HubError:
                raise
            except Exception as err:
                _raise_translated(err, "pulling", repo_id, endpoint, token_sent, revision)
        if report.mismatches or report.missing_paths:
            bad = [m["path"] for m in report.mismatches] + list(report.missing_paths)
            raise HubIntegrityError(
                f"Pulling {repo_id} at {revision} ({commit[:12]}) from {endpoint}: {len(bad)} file(s) differ from "
                f"the server's checksums ({', '.join(bad[:3])}). Nothing was written to {root}; pull again.",
                repo_id=repo_id,
                endpoint=endpoint,
            )
        _move_into_place(staging, root)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    # Everything is local now: this opens the files at root without any request.
    return LeRobotDataset(repo_id, root=root, revision=commit, **dataset_kwargs)


def _resolve_commit(api: HfApi, repo_id: str, revision: str, endpoint: str, token: str | None) -> str:
    """The commit a version tag, branch or commit id stands for on the server, now."""
    if _COMMIT_RE.match(revision):
        return revision
    refs = api.list_repo_refs(repo_id, repo_type="dataset")
    targets = {ref.name: ref.target_commit for ref in refs.branches}
    targets.update({ref.name: ref.target_commit for ref in refs.tags})
    if revision not in targets and is_valid_version(revision):
        versions = sorted(name for name in targets if is_valid_version(name))
        if not versions:
            raise HubNotFoundError(
                f"{repo_id} on {endpoint} has no '{revision}' version tag, so there is no complete dataset to pull. "
                "The tag is created at the very end of a push: if a push failed, run push_dataset() again "
                "(files already uploaded are not re-sent), then pull.",
                repo_id=repo_id,
                endpoint=endpoint,
            )
        # LeRobot's own rule: the exact version, else the latest compatible one.
        try:
            revision = get_safe_version(repo_id, revision, **({} if token is None else {"token": token}))
        except (CompatibilityError, NotImplementedError) as err:  # LeRobot raises the latter for most majors
            raise HubNotFoundError(
                f"{repo_id} on {endpoint} has no version compatible with {revision!r} (versions: {versions}). "
                f"This LeRobot reads {CODEBASE_VERSION} datasets: pull one of those with a matching LeRobot, "
                "or push the dataset again with this one.",
                repo_id=repo_id,
                endpoint=endpoint,
            ) from err
    if revision not in targets:
        raise HubNotFoundError(
            f"{repo_id} on {endpoint} has no branch or tag {revision!r} (tags: {sorted(t.name for t in refs.tags)}). "
            f"Pull one of those, or push the dataset with that tag first.",
            repo_id=repo_id,
            endpoint=endpoint,
        )
    return targets[revision]


def _move_into_place(staging: Path, root: Path) -> None:
    """Replace root with staging by renames; a crash leaves the old root or the new one, not a mix."""
    old = None
    if root.exists():
        old = root.with_name(f".{root.name}.old-{secrets.token_hex(4)}")
        os.replace(root, old)
    os.replace(staging, root)
    if old is not None and old.is_dir():
        shutil.rmtree(old, ignore_errors=True)
    elif old is not None:
        old.unlink(missing_ok=True)


# ---- error translation ------------------------------------------------------------------


def _token_sent(token: str | None) -> bool:
    return bool(token) or get_token() is not None


def _find_cause(err: BaseException, kinds) -> BaseException | None:
    """The first exception of `kinds` in `err`'s chain (huggingface_hub wraps upload errors)."""
    current: BaseException | None = err
    for _ in range(_CAUSE_DEPTH):
        if current is None:
            return None
        if isinstance(current, kinds):
            return current
        current = current.__cause__ or current.__context__
    return None


def _raise_translated(err: Exception, action: str, repo_id: str, endpoint: str, token_sent: bool, revision):
    """Raise the HubError that explains `err`, chained to it; re-raise `err` when it is no hub failure."""
    translated = _translate(err, action, repo_id, endpoint, token_sent, revision)
    if translated is err:
        raise err
    raise translated from err


def _translate(err: Exception, action: str, repo_id: str, endpoint: str, token_sent: bool, revision: str | None):
    """A HubError with the repo, the server and the fix, or `err` itself when it is not a hub failure."""
    kwargs = {"repo_id": repo_id, "endpoint": endpoint}
    namespace, name = repo_id.split("/")
    http = _find_cause(err, HfHubHTTPError)
    response = getattr(http, "response", None)
    if response is not None:
        status = response.status_code
        said = response.headers.get("X-Error-Message") or str(http).strip().splitlines()[0]
        if status == 401 and not token_sent:
            return HubAuthenticationError(
                f"{endpoint} refused {action} {repo_id} without a token (401: {said}). Pass token=..., set the "
                "HF_TOKEN environment variable, or log in with `hf auth login`; pushing needs write access.",
                **kwargs,
            )
        if status == 401:
            return HubAuthenticationError(
                f"{endpoint} refused the token while {action} {repo_id} (401: {said}). Check the token given as "
                "token= or in HF_TOKEN: it must be valid on this server (and have write access for a push).",
                **kwargs,
            )
        if status == 403:
            return HubPermissionError(
                f"{endpoint} forbids {action} {repo_id} with this token (403: {said}). Push to a namespace the "
                f"token may write to (your user or organisation, e.g. '<your-username>/{name}'), or ask the "
                f"owner of '{namespace}' for write access.",
                **kwargs,
            )
        if isinstance(http, RevisionNotFoundError):
            return HubNotFoundError(
                f"{repo_id} on {endpoint} has no revision {revision!r} ({said}). Check the tag, branch or commit.",
                **kwargs,
            )
        if isinstance(http, RepositoryNotFoundError) or status == 404:
            return HubNotFoundError(
                f"{repo_id} was not found on {endpoint} while {action} it ({said}). Check the repo id and the "
                "endpoint (HF_ENDPOINT); a private repository is visible only with its owner's token.",
                **kwargs,
            )
    network = _find_cause(err, (httpx.TransportError, ConnectionError))
    if network is not None:
        if action == "pushing":
            outcome = (
                f"The push did not complete: the '{revision}' tag was not moved, so readers still get the "
                "previous version, if any. Once the server is reachable, push again; files already "
                "uploaded are not sent twice."
            )
        else:
            outcome = "Nothing was written to the target directory; pull again once the server is reachable."
        what = "Could not connect to" if isinstance(network, httpx.ConnectError) else "Lost the connection to"
        return HubConnectionError(
            f"{what} {endpoint} while {action} {repo_id} ({type(network).__name__}: {network}). "
            f"{outcome} Check that the server is running and that HF_ENDPOINT / endpoint= is right.",
            **kwargs,
        )
    return err
