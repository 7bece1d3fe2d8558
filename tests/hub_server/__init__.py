"""A small Hugging Face Hub-API server for the test suite (test infrastructure, not shipped).

It speaks enough of the Hub's HTTP API for the real ``huggingface_hub`` client and LeRobot's
``push_to_hub()`` / ``LeRobotDataset(repo_id)`` flow: repositories with commits, branches and
tags, regular and LFS uploads, downloads with ETag and byte ranges, and token checks.
No installable package provides such a server offline (see DESIGN.md, "The hub-style store").

Modules, one concept each:
    errors   the error types the HTTP layer turns into Hub-style error responses
    storage  repositories on disk: content-addressed objects, commit records, refs
    auth     tokens -> users, write permissions, signed LFS upload URLs
    faults   fault injection (die mid-push) for failure tests
    http_io  HTTP plumbing: request bodies (also chunked), JSON and Hub-style error responses
    server   routing and the Hub API handlers, and the command line

Run it from the ``tests`` directory (the ``tests`` name itself is shadowed by a ``tests``
package that a dependency installs into site-packages):

    cd tests && python -m hub_server.server --root /tmp/hub --port 0 --token alice=hf_alice
"""
