"""Fixtures for hub tests: the loopback Hub-API server (tests/hub_server) and a clean client setup.

The server runs in its own process, started on port 0 (the OS picks a free port, which the
server writes to a port file) and stopped by PID. One server serves the whole session; tests
that kill or restart a server (fault injection) start their own with `start_hub_server`.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from huggingface_hub import constants

from tiny_dataset import make_tiny_dataset

TESTS_DIR = Path(__file__).resolve().parents[1]
TOKENS = {"alice": "hf_test_alice_write", "bob": "hf_test_bob_write", "carol": "hf_test_carol_read"}
READ_ONLY_USERS = ("carol",)
STARTUP_TIMEOUT_S = 30.0
STOP_TIMEOUT_S = 10.0


@dataclass
class HubServer:
    endpoint: str
    port: int
    root: Path
    log: Path
    process: subprocess.Popen
    tokens: dict[str, str]

    def stop(self) -> None:
        """Terminate the server by its PID (and only it), waiting for it to exit."""
        if self.process.poll() is None:
            os.kill(self.process.pid, signal.SIGTERM)
            try:
                self.process.wait(timeout=STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                os.kill(self.process.pid, signal.SIGKILL)
                self.process.wait(timeout=STOP_TIMEOUT_S)

    def wait_exit(self, timeout: float = STOP_TIMEOUT_S) -> int:
        return self.process.wait(timeout=timeout)

    def log_text(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""


def start_hub_server(root: Path, log: Path, *extra_args: str) -> HubServer:
    """Start tests/hub_server on 127.0.0.1 with a free port and wait until it listens."""
    root.mkdir(parents=True, exist_ok=True)
    port_file = root.parent / f"{root.name}.port"
    port_file.unlink(missing_ok=True)
    token_args = [
        arg
        for user, token in TOKENS.items()
        for arg in ("--token", f"{user}={token}" + (":read" if user in READ_ONLY_USERS else ""))
    ]
    command = [sys.executable, "-m", "hub_server.server", "--root", str(root), "--port", "0"]
    command += ["--port-file", str(port_file), "--verbose", *token_args, *extra_args]
    with open(log, "ab") as log_file:
        # cwd=tests/ so that `hub_server` imports from here: a dependency (draccus) installs a
        # top-level `tests` package into site-packages, which shadows `python -m tests.hub_server`.
        process = subprocess.Popen(command, cwd=TESTS_DIR, stdout=log_file, stderr=subprocess.STDOUT)
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while not port_file.exists():
        if process.poll() is not None:
            raise RuntimeError(f"hub server exited with code {process.returncode}:\n{log.read_text(errors='replace')}")
        if time.monotonic() > deadline:
            os.kill(process.pid, signal.SIGKILL)
            process.wait()
            raise RuntimeError(f"hub server did not start within {STARTUP_TIMEOUT_S} s:\n{log.read_text()}")
        time.sleep(0.05)
    port = int(port_file.read_text())
    return HubServer(f"http://127.0.0.1:{port}", port, root, log, process, dict(TOKENS))


@pytest.fixture(scope="session")
def hub_server(tmp_path_factory) -> HubServer:
    base = tmp_path_factory.mktemp("hub_server")
    server = start_hub_server(base / "store", base / "server.log")
    yield server
    server.stop()


@pytest.fixture
def hub_server_factory(tmp_path):
    """Start extra servers (own root, own port) for tests that crash or restart them."""
    started: list[HubServer] = []

    def start(root: Path, *extra_args: str) -> HubServer:
        server = start_hub_server(root, tmp_path / f"server-{len(started)}.log", *extra_args)
        started.append(server)
        return server

    yield start
    for server in started:
        server.stop()


@pytest.fixture(autouse=True)
def isolated_hub_client(monkeypatch, tmp_path):
    """No developer login, no HF_ENDPOINT and no offline mode leak into hub tests.

    `make test` sets HF_HUB_OFFLINE=1 for the whole suite; huggingface_hub read it at import,
    so the constant is what must change for these tests, which talk to the loopback server.
    Xet is left on, as in a default install (hf_xet is a dependency), so that the tests show
    lerobot_mila.data.hub switching it off by itself for a self-hosted server.
    """
    monkeypatch.setattr(constants, "HF_HUB_OFFLINE", False)
    monkeypatch.setattr(constants, "HF_HUB_DISABLE_XET", False)
    for name in ("HF_HUB_OFFLINE", "HF_HUB_DISABLE_XET", "HF_TOKEN", "HUGGING_FACE_HUB_TOKEN", "HF_ENDPOINT"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setattr(constants, "HF_TOKEN_PATH", str(tmp_path / "no-login" / "token"))
    monkeypatch.setattr(constants, "HF_STORED_TOKENS_PATH", str(tmp_path / "no-login" / "stored_tokens"))


@pytest.fixture(scope="session")
def tiny(tmp_path_factory):
    """A finalized tiny dataset and the frames written to it (shared: pushing never modifies it)."""
    return make_tiny_dataset(tmp_path_factory.mktemp("tiny") / "alice_tiny", "alice/tiny")


@pytest.fixture(scope="session")
def tiny_v2(tmp_path_factory):
    """A different dataset (other content, one more episode) to push as an update."""
    return make_tiny_dataset(tmp_path_factory.mktemp("tiny_v2") / "alice_tiny", "alice/tiny", (10, 11, 13, 12), seed=1)
