"""Pushing and pulling datasets through lerobot_mila.data.hub against the loopback Hub server.

Everything goes through the real huggingface_hub client, LeRobotDataset.push_to_hub() and
LeRobotDataset(repo_id, root=..., revision=...); the server is tests/hub_server.
"""

from __future__ import annotations

import hashlib
import json
import os
import types
from pathlib import Path

import numpy as np
import pytest
import torch
from huggingface_hub import HfApi, constants
from huggingface_hub.repocard import RepoCard
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_mila.data.hub import (
    CODEBASE_VERSION,
    HubAuthenticationError,
    HubConnectionError,
    HubError,
    HubIntegrityError,
    HubNotFoundError,
    HubPermissionError,
    hub_session,
    pull_dataset,
    push_dataset,
)
from tiny_dataset import TASK

FRAME_KEYS = (
    "observation.images.top",
    "observation.state",
    "action",
    "subtask_index",
    "timestamp",
    "frame_index",
    "episode_index",
    "index",
    "task_index",
)
FAULT_EXIT_CODE = 75  # tests/hub_server/faults.py


def file_hashes(root: Path) -> dict[str, str]:
    """sha256 of every file under root, by relative path, without huggingface_hub's download cache."""
    return {
        path.relative_to(root).as_posix(): hashlib.sha256(path.read_bytes()).hexdigest()
        for path in sorted(root.rglob("*"))
        if path.is_file() and ".cache" not in path.relative_to(root).parts
    }


def assert_same_dataset(pulled: LeRobotDataset, original_root: Path, written: list[list[dict]]) -> None:
    """Every frame, state and action of `pulled` equals the original dataset and what was written."""
    assert pulled.meta.total_episodes == len(written)
    original = LeRobotDataset("local/original", root=original_root)
    flat = [frame for episode in written for frame in episode]
    assert len(pulled) == len(original) == len(flat)
    for i, frame in enumerate(flat):
        got, want = pulled[i], original[i]
        for key in FRAME_KEYS:
            assert torch.equal(got[key], want[key]), f"frame {i}: {key} differs from the original"
        assert got["task"] == TASK
        np.testing.assert_array_equal(got["observation.state"].numpy(), frame["observation.state"])
        np.testing.assert_array_equal(got["action"].numpy(), frame["action"])
        assert got["subtask_index"].item() == frame["subtask_index"][0]
    # Video is lossy: check each decoded frame is closest to the very frame written at that step.
    start = 0
    for episode in written:
        raw = np.stack([f["observation.images.top"] for f in episode]).astype(np.float32) / 255.0
        for step in range(len(episode)):
            decoded = pulled[start + step]["observation.images.top"].permute(1, 2, 0).numpy()
            assert int(np.abs(raw - decoded).mean(axis=(1, 2, 3)).argmin()) == step
        start += len(episode)
    # And byte for byte: every file of the original arrived unchanged.
    pulled_files = file_hashes(Path(pulled.root))
    for path, digest in file_hashes(original_root).items():
        assert pulled_files.get(path) == digest, f"{path} differs after the round trip"


def tag_target(api: HfApi, repo_id: str, tag: str = CODEBASE_VERSION) -> str | None:
    refs = api.list_repo_refs(repo_id, repo_type="dataset")
    return {ref.name: ref.target_commit for ref in refs.tags}.get(tag)


def no_partial_dirs(parent: Path) -> bool:
    return not any(".partial-" in p.name or ".old-" in p.name for p in parent.iterdir())


# ---- round trip -------------------------------------------------------------------------


def test_push_then_pull_by_repo_id_at_version_tag(hub_server, tiny, tmp_path, monkeypatch):
    """HF_ENDPOINT + HF_TOKEN select the server and the user, as a user would set them."""
    dataset, written = tiny
    monkeypatch.setenv("HF_ENDPOINT", hub_server.endpoint)
    monkeypatch.setenv("HF_TOKEN", hub_server.tokens["alice"])
    result = push_dataset(dataset, "alice/roundtrip")

    api = HfApi(endpoint=hub_server.endpoint, token=hub_server.tokens["alice"])
    head = {ref.name: ref.target_commit for ref in api.list_repo_refs("alice/roundtrip", repo_type="dataset").branches}
    assert result.tag == CODEBASE_VERSION == "v3.0"
    assert tag_target(api, "alice/roundtrip") == result.commit == head["main"]
    assert "alice/roundtrip" in str(result)

    cache = tmp_path / "empty_cache"
    cache.mkdir()
    pulled = pull_dataset("alice/roundtrip", root=cache / "roundtrip")
    assert pulled.revision == result.commit  # pinned to the commit the tag stood for
    assert_same_dataset(pulled, Path(dataset.root), written)
    assert (Path(pulled.root) / "README.md").is_file()  # the dataset card went through the self-hosted server
    assert no_partial_dirs(cache)


def test_second_push_updates_dataset_and_moves_tag(hub_server, tiny, tiny_v2, tmp_path):
    endpoint, token = hub_server.endpoint, hub_server.tokens["alice"]
    api = HfApi(endpoint=endpoint, token=token)
    endpoint_before, validate_before, xet_before = constants.ENDPOINT, RepoCard.validate, constants.HF_HUB_DISABLE_XET
    first = push_dataset(tiny[0], "alice/updated", endpoint=endpoint, token=token)
    # A file only the first version had (as if it had been bigger): the update must remove it.
    with hub_session(endpoint, token) as session_api:
        session_api.upload_file(
            path_or_fileobj=b"stale", path_in_repo="data/chunk-000/file-009.parquet", repo_id="alice/updated",
            repo_type="dataset",
        )
    second = push_dataset(tiny_v2[0], "alice/updated", endpoint=endpoint, token=token)
    # The session restored the client's process-wide settings.
    assert constants.ENDPOINT == endpoint_before and RepoCard.validate is validate_before
    assert "HF_TOKEN" not in os.environ and constants.HF_HUB_DISABLE_XET == xet_before

    assert second.commit != first.commit
    assert tag_target(api, "alice/updated") == second.commit
    assert "data/chunk-000/file-009.parquet" not in api.list_repo_files("alice/updated", repo_type="dataset")
    pulled = pull_dataset("alice/updated", root=tmp_path / "latest", endpoint=endpoint, token=token)
    assert_same_dataset(pulled, Path(tiny_v2[0].root), tiny_v2[1])
    # The first version is still there, by its commit; a public dataset needs no token to pull.
    old = pull_dataset("alice/updated", root=tmp_path / "old", revision=first.commit, endpoint=endpoint)
    assert old.meta.total_episodes == len(tiny[1])
    assert file_hashes(Path(old.root))["data/chunk-000/file-000.parquet"] == (
        file_hashes(Path(tiny[0].root))["data/chunk-000/file-000.parquet"]
    )


# ---- tokens and permissions -------------------------------------------------------------


def test_wrong_token_is_refused_and_local_dataset_untouched(hub_server, tiny):
    dataset, _ = tiny
    before = file_hashes(Path(dataset.root))
    with pytest.raises(HubAuthenticationError) as caught:
        push_dataset(dataset, "alice/wrong_token", endpoint=hub_server.endpoint, token="hf_not_a_valid_token")
    message = str(caught.value)
    assert "401" in message and "alice/wrong_token" in message and "token" in message and "HF_TOKEN" in message
    assert isinstance(caught.value, PermissionError)
    assert file_hashes(Path(dataset.root)) == before
    api = HfApi(endpoint=hub_server.endpoint, token=hub_server.tokens["alice"])
    assert not api.repo_exists("alice/wrong_token", repo_type="dataset")


def test_anonymous_push_is_refused(hub_server, tiny):
    with pytest.raises(HubAuthenticationError, match=r"without a token.*HF_TOKEN"):
        push_dataset(tiny[0], "alice/anonymous", endpoint=hub_server.endpoint)


@pytest.mark.parametrize("bob_repo_exists", [False, True], ids=["new-repo", "existing-repo"])
def test_other_users_namespace_is_forbidden(hub_server, tiny, bob_repo_exists):
    repo_id = f"bob/not_alices_{'existing' if bob_repo_exists else 'new'}"
    if bob_repo_exists:
        HfApi(endpoint=hub_server.endpoint, token=hub_server.tokens["bob"]).create_repo(repo_id, repo_type="dataset")
    with pytest.raises(HubPermissionError) as caught:
        push_dataset(tiny[0], repo_id, endpoint=hub_server.endpoint, token=hub_server.tokens["alice"])
    message = str(caught.value)
    assert "403" in message and repo_id in message and "'bob'" in message


def test_read_only_token_cannot_push(hub_server, tiny):
    with pytest.raises(HubPermissionError, match="read-only"):
        push_dataset(tiny[0], "carol/read_only", endpoint=hub_server.endpoint, token=hub_server.tokens["carol"])


def test_pull_with_wrong_token_or_of_someone_elses_private_repo(hub_server, tmp_path):
    HfApi(endpoint=hub_server.endpoint, token=hub_server.tokens["bob"]).create_repo(
        "bob/private_data", repo_type="dataset", private=True
    )
    target = tmp_path / "never_written"
    with pytest.raises(HubAuthenticationError, match="401"):
        pull_dataset("bob/private_data", root=target, endpoint=hub_server.endpoint, token="hf_wrong")
    with pytest.raises(HubNotFoundError, match="private"):
        pull_dataset("bob/private_data", root=target, endpoint=hub_server.endpoint, token=hub_server.tokens["alice"])
    with pytest.raises(HubNotFoundError):
        pull_dataset("bob/private_data", root=target, endpoint=hub_server.endpoint)
    assert not target.exists() and no_partial_dirs(tmp_path)


# ---- bad input --------------------------------------------------------------------------

# A closed port: if a request were made, the error would be a HubConnectionError, not ValueError.
UNREACHABLE = "http://127.0.0.1:9"


@pytest.mark.parametrize(
    "repo_id",
    ["tiny", "alice/tiny/extra", "alice/", "/tiny", "al ice/tiny", "alice/ti--ny", "alice/.tiny", "alice/tiny.git"],
)
def test_bad_repo_id_is_refused_up_front(tiny, tmp_path, repo_id):
    with pytest.raises(ValueError, match="namespace/name|'your-username/|'.git'"):
        push_dataset(tiny[0], repo_id, endpoint=UNREACHABLE, token="hf_x")
    with pytest.raises(ValueError, match="namespace/name|'your-username/|'.git'"):
        pull_dataset(repo_id, root=tmp_path / "x", endpoint=UNREACHABLE)


def test_offline_mode_is_named_as_the_cause(tiny, monkeypatch):
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", True)
    with pytest.raises(HubError, match="HF_HUB_OFFLINE"):
        push_dataset(tiny[0], "alice/offline", endpoint=UNREACHABLE, token="hf_x")


def test_pull_refuses_a_non_empty_root(hub_server, tmp_path):
    root = tmp_path / "occupied"
    root.mkdir()
    (root / "keep.txt").write_text("mine")
    with pytest.raises(FileExistsError, match="overwrite=True"):
        pull_dataset("alice/roundtrip", root=root, endpoint=hub_server.endpoint)
    assert (root / "keep.txt").read_text() == "mine"


# ---- a server that dies mid-push ---------------------------------------------------------


def test_server_dying_mid_push_gives_clear_error_and_retry_succeeds(hub_server_factory, tiny, tiny_v2, tmp_path):
    store = tmp_path / "store"
    token = "hf_test_alice_write"
    repo_id = "alice/crashy"

    # 1. The server dies inside the commit of the first push: every LFS object and the commit
    #    record are on its disk, the branch was not moved yet.
    dying = hub_server_factory(store, "--fail-at", "commit:1")
    with pytest.raises(HubConnectionError) as caught:
        push_dataset(tiny[0], repo_id, endpoint=dying.endpoint, token=token)
    assert dying.wait_exit() == FAULT_EXIT_CODE
    message = str(caught.value)
    assert repo_id in message and dying.endpoint in message and "push again" in message

    # 2. After a restart nothing half-written is visible: no version tag, main at its initial
    #    commit, the unpublished commit not served even by its id, and a pull fails cleanly.
    server = hub_server_factory(store)
    api = HfApi(endpoint=server.endpoint, token=token)
    assert tag_target(api, repo_id) is None
    assert api.list_repo_files(repo_id, repo_type="dataset") == [".gitattributes"]
    commit_records = list((store / "repos" / "dataset" / "alice" / "crashy" / "commits").glob("*.json"))
    assert len(commit_records) == 2  # the initial commit and the unpublished one
    for record in commit_records:
        if json.loads(record.read_text())["title"] != "initial commit":
            assert not api.revision_exists(repo_id, revision=record.stem, repo_type="dataset")
    cache = tmp_path / "cache"
    with pytest.raises(HubNotFoundError, match="no 'v3.0' version tag.*push_dataset"):
        pull_dataset(repo_id, root=cache / "crashy", endpoint=server.endpoint, token=token)
    assert not (cache / "crashy").exists() and no_partial_dirs(cache)

    # 3. The retry succeeds (the LFS objects are already there) and the pull is complete.
    first = push_dataset(tiny[0], repo_id, endpoint=server.endpoint, token=token)
    assert "PUT /_lfs/upload/" not in server.log_text()
    pulled = pull_dataset(repo_id, root=cache / "crashy", endpoint=server.endpoint, token=token)
    assert_same_dataset(pulled, Path(tiny[0].root), tiny[1])
    server.stop()

    # 4. Dying in the middle of an update leaves the tag on the previous, complete version.
    dying = hub_server_factory(store, "--fail-at", "commit:1")
    with pytest.raises(HubConnectionError, match="tag was not moved"):
        push_dataset(tiny_v2[0], repo_id, endpoint=dying.endpoint, token=token)
    assert dying.wait_exit() == FAULT_EXIT_CODE
    server = hub_server_factory(store)
    api = HfApi(endpoint=server.endpoint, token=token)
    assert tag_target(api, repo_id) == first.commit
    again = pull_dataset(repo_id, root=cache / "after_failed_update", endpoint=server.endpoint, token=token)
    assert again.meta.total_episodes == len(tiny[1])
    assert file_hashes(Path(again.root)) == file_hashes(Path(pulled.root))


# ---- the local side of a pull ------------------------------------------------------------


@pytest.mark.parametrize("existing", [False, True], ids=["new-root", "overwrite"])
def test_pull_that_fails_verification_leaves_root_as_it_was(hub_server, tiny, tmp_path, monkeypatch, existing):
    """Bytes that do not match the server's checksums never reach root; an old dataset there stays."""
    endpoint, token = hub_server.endpoint, hub_server.tokens["alice"]
    push_dataset(tiny[0], "alice/verified", endpoint=endpoint, token=token)
    root = tmp_path / "target"
    if existing:
        root.mkdir()
        (root / "previous.txt").write_text("previous dataset")

    def corrupted(self, repo_id, *, revision, local_dir, **kwargs):
        # As if a file had arrived damaged: the check that pull_dataset runs reports a mismatch.
        mismatch = {"path": "data/chunk-000/file-000.parquet", "expected": "00", "actual": "11", "algorithm": "sha256"}
        return types.SimpleNamespace(mismatches=[mismatch], missing_paths=[], extra_paths=[])

    monkeypatch.setattr(HfApi, "verify_repo_checksums", corrupted)
    with pytest.raises(HubIntegrityError, match="data/chunk-000/file-000.parquet"):
        pull_dataset("alice/verified", root=root, endpoint=endpoint, token=token, overwrite=existing)
    if existing:
        assert file_hashes(root) == {"previous.txt": hashlib.sha256(b"previous dataset").hexdigest()}
    else:
        assert not root.exists()
    assert no_partial_dirs(tmp_path)
