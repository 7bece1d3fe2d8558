"""The loopback Hub server answers the way huggingface_hub expects (protocol details the dataset
tests rely on without showing them): byte ranges, error codes, tokens, visibility."""

from __future__ import annotations

import hashlib

import httpx
import pytest
from huggingface_hub import HfApi, constants
from huggingface_hub.errors import HfHubHTTPError, RevisionNotFoundError


@pytest.fixture(autouse=True)
def lfs_uploads(monkeypatch):
    """These tests drive the client directly, not through lerobot_mila.data.hub: no Xet here either."""
    monkeypatch.setattr(constants, "HF_HUB_DISABLE_XET", True)


@pytest.fixture(scope="module")
def repo(hub_server):
    """alice/protocol with one regular and one LFS file."""
    api = HfApi(endpoint=hub_server.endpoint, token=hub_server.tokens["alice"])
    with pytest.MonkeyPatch.context() as patch:  # module scope runs before the per-test fixtures
        patch.setattr(constants, "HF_HUB_OFFLINE", False)
        patch.setattr(constants, "HF_HUB_DISABLE_XET", True)
        api.create_repo("alice/protocol", repo_type="dataset", exist_ok=True)
        for path, content in (("digits.txt", b"0123456789"), ("blob.bin", bytes(range(256)) * 8)):
            api.upload_file(path_or_fileobj=content, path_in_repo=path, repo_id="alice/protocol", repo_type="dataset")
    return api


def resolve_url(hub_server, path: str, revision: str = "main") -> str:
    return f"{hub_server.endpoint}/datasets/alice/protocol/resolve/{revision}/{path}"


def test_resolve_headers_and_byte_ranges(hub_server, repo):
    head = httpx.head(resolve_url(hub_server, "digits.txt"))
    assert head.status_code == 200 and head.headers["Content-Length"] == "10"
    assert head.headers["X-Repo-Commit"] == repo.repo_info("alice/protocol", repo_type="dataset").sha
    lfs_etag = httpx.head(resolve_url(hub_server, "blob.bin")).headers["ETag"].strip('"')
    tree = {f.path: f for f in repo.list_repo_tree("alice/protocol", repo_type="dataset")}
    assert lfs_etag == tree["blob.bin"].lfs.sha256
    part = httpx.get(resolve_url(hub_server, "digits.txt"), headers={"Range": "bytes=3-5"})
    assert part.status_code == 206 and part.content == b"345" and part.headers["Content-Range"] == "bytes 3-5/10"
    assert httpx.get(resolve_url(hub_server, "digits.txt"), headers={"Range": "bytes=7-"}).content == b"789"
    assert httpx.get(resolve_url(hub_server, "digits.txt"), headers={"Range": "bytes=-2"}).content == b"89"
    assert httpx.get(resolve_url(hub_server, "digits.txt"), headers={"Range": "bytes=10-"}).status_code == 416
    missing = httpx.head(resolve_url(hub_server, "nope.txt"))
    assert missing.status_code == 404 and missing.headers["X-Error-Code"] == "EntryNotFound"


def test_tags_and_branches(hub_server, repo):
    with pytest.raises(RevisionNotFoundError):
        repo.delete_tag("alice/protocol", tag="v0.0-missing", repo_type="dataset")
    raw = httpx.delete(
        f"{hub_server.endpoint}/api/datasets/alice/protocol/tag/missing",
        headers={"Authorization": f"Bearer {hub_server.tokens['alice']}"},
    )
    assert raw.status_code == 404 and raw.headers["X-Error-Code"] == "RevisionNotFound"
    repo.create_tag("alice/protocol", tag="t1", repo_type="dataset")
    with pytest.raises(HfHubHTTPError, match="409"):
        repo.create_tag("alice/protocol", tag="t1", repo_type="dataset")
    repo.create_branch("alice/protocol", branch="dev", repo_type="dataset")
    repo.upload_file(
        path_or_fileobj=b"dev", path_in_repo="dev.txt", repo_id="alice/protocol", repo_type="dataset", revision="dev"
    )
    assert "dev.txt" in repo.list_repo_files("alice/protocol", repo_type="dataset", revision="dev")
    assert "dev.txt" not in repo.list_repo_files("alice/protocol", repo_type="dataset", revision="t1")
    assert httpx.get(resolve_url(hub_server, "dev.txt", "t1")).status_code == 404


def test_tokens(hub_server, repo):
    assert repo.whoami()["name"] == "alice"
    assert httpx.get(f"{hub_server.endpoint}/api/whoami-v2").status_code == 401
    bad = httpx.get(f"{hub_server.endpoint}/api/whoami-v2", headers={"Authorization": "Bearer hf_nope"})
    assert bad.status_code == 401 and bad.headers["X-Error-Message"] == "Invalid credentials in Authorization header"
    # Public reads need no token; an invalid token is refused even for reads, as on the Hub.
    assert httpx.get(resolve_url(hub_server, "digits.txt")).status_code == 200
    with_bad_token = httpx.get(resolve_url(hub_server, "digits.txt"), headers={"Authorization": "Bearer hf_nope"})
    assert with_bad_token.status_code == 401
    anonymous = httpx.post(
        f"{hub_server.endpoint}/api/datasets/alice/protocol/preupload/main", json={"files": []}
    )
    assert anonymous.status_code == 401
    as_bob = HfApi(endpoint=hub_server.endpoint, token=hub_server.tokens["bob"])
    with pytest.raises(HfHubHTTPError, match="403"):
        as_bob.upload_file(path_or_fileobj=b"x", path_in_repo="x.txt", repo_id="alice/protocol", repo_type="dataset")


@pytest.mark.parametrize("body", [{"visibility": "private"}, {"private": True}], ids=["visibility", "private-flag"])
def test_private_repos_are_hidden_from_others(hub_server, body):
    name = "private_" + next(iter(body))
    created = httpx.post(
        f"{hub_server.endpoint}/api/repos/create",
        json={"name": name, "type": "dataset", **body},
        headers={"Authorization": f"Bearer {hub_server.tokens['alice']}"},
    )
    assert created.status_code == 200
    alice = HfApi(endpoint=hub_server.endpoint, token=hub_server.tokens["alice"])
    assert alice.repo_info(f"alice/{name}", repo_type="dataset").private is True
    for token in (hub_server.tokens["bob"], False):  # another user, anonymous
        api = HfApi(endpoint=hub_server.endpoint, token=token)
        assert not api.repo_exists(f"alice/{name}", repo_type="dataset")


def test_lfs_upload_checks_signature_and_content(hub_server, repo):
    content = b"lfs object content" * 100
    oid = hashlib.sha256(content).hexdigest()
    auth = {"Authorization": f"Bearer {hub_server.tokens['alice']}"}
    batch = httpx.post(
        f"{hub_server.endpoint}/datasets/alice/protocol.git/info/lfs/objects/batch",
        json={"operation": "upload", "transfers": ["basic"], "objects": [{"oid": oid, "size": len(content)}]},
        headers=auth,
    )
    assert batch.status_code == 200
    actions = batch.json()["objects"][0]["actions"]
    upload_url = actions["upload"]["href"]
    assert httpx.put(upload_url.split("&sig=")[0] + "&sig=forged", content=content).status_code == 403
    assert httpx.put(upload_url, content=content[:-1] + b"!").status_code == 400  # not the announced sha256
    # Streamed with chunked transfer encoding, as httpx does for bodies of unknown length.
    chunks = (content[i : i + 500] for i in range(0, len(content), 500))
    assert httpx.put(upload_url, content=chunks).status_code == 200
    verify = httpx.post(actions["verify"]["href"], json={"oid": oid, "size": len(content)}, headers=auth)
    assert verify.status_code == 200
    again = httpx.post(
        f"{hub_server.endpoint}/datasets/alice/protocol.git/info/lfs/objects/batch",
        json={"operation": "upload", "objects": [{"oid": oid, "size": len(content)}]},
        headers=auth,
    )
    assert "actions" not in again.json()["objects"][0]  # already stored: nothing to upload


def test_dying_during_an_lfs_upload_keeps_the_objects_already_stored(hub_server_factory, tmp_path):
    """--fail-at lfs-upload:N exits right after storing the N-th object; a restart still has it."""
    store = tmp_path / "store"
    server = hub_server_factory(store, "--fail-at", "lfs-upload:1")
    auth = {"Authorization": f"Bearer {server.tokens['alice']}"}
    HfApi(endpoint=server.endpoint, token=server.tokens["alice"]).create_repo("alice/lfs", repo_type="dataset")
    content = b"\0binary" * 1000
    obj = {"oid": hashlib.sha256(content).hexdigest(), "size": len(content)}
    batch_url = f"{server.endpoint}/datasets/alice/lfs.git/info/lfs/objects/batch"
    batch = httpx.post(batch_url, json={"operation": "upload", "objects": [obj]}, headers=auth).json()
    with pytest.raises(httpx.RemoteProtocolError):  # the server is gone before it answers
        httpx.put(batch["objects"][0]["actions"]["upload"]["href"], content=content)
    assert server.wait_exit() == 75
    restarted = hub_server_factory(store)
    again = httpx.post(
        batch_url.replace(server.endpoint, restarted.endpoint),
        json={"operation": "upload", "objects": [obj]},
        headers=auth,
    ).json()
    assert "actions" not in again["objects"][0]


def test_tree_listing_pages_through_link_headers(hub_server, repo):
    url = f"{hub_server.endpoint}/api/datasets/alice/protocol/tree/main?recursive=true&limit=1"
    seen = []
    for _ in range(20):  # bounded: the repo has a handful of files
        page = httpx.get(url)
        seen += [item["path"] for item in page.json()]
        if "next" not in page.links:
            break
        url = page.links["next"]["url"]
    assert seen == sorted(f.path for f in repo.list_repo_tree("alice/protocol", repo_type="dataset", recursive=True))
    assert {".gitattributes", "digits.txt", "blob.bin"} <= set(seen)
