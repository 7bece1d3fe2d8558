#!/usr/bin/env bash
# Idempotent setup on a fresh machine: system FFmpeg (torchcodec decodes through it),
# a Python 3.12 venv in .venv, and this project installed editable with its test extra.
set -euo pipefail
cd "$(dirname "$0")/.."

if ! ldconfig -p | grep -q 'libavutil\.so'; then
    echo "[setup] installing FFmpeg libraries (apt)"
    SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends ffmpeg >/dev/null
fi

PY=""
for candidate in "$HOME/.pyenv/versions/$(cat .python-version)/bin/python" python3.12; do
    if command -v "$candidate" >/dev/null 2>&1 && "$candidate" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))'; then
        PY="$candidate"; break
    fi
done
if [ -z "$PY" ]; then
    echo "[setup] Python 3.12 not found: install it with pyenv ('pyenv install $(cat .python-version)')" >&2
    exit 1
fi

if [ ! -x .venv/bin/python ]; then
    echo "[setup] creating .venv with $PY"
    "$PY" -m venv .venv
fi
# The install is redone only when what it depends on changed, so a second run takes seconds.
STAMP=.venv/.installed
WANT="$(cat pyproject.toml scripts/setup.sh | sha256sum | cut -d' ' -f1)"
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$WANT" ]; then
    echo "[setup] up to date"
    exit 0
fi
.venv/bin/python -m pip install -q --upgrade pip 2>&1 | grep -v "^WARNING: Location" || true
echo "[setup] installing lerobot_policy_mila[test] (editable); the first time this downloads ~2.3 GB"
.venv/bin/python -m pip install -q -e '.[test]' 2>&1 | grep -v "^WARNING: Location" || true
.venv/bin/python -c "import lerobot_mila, lerobot, mujoco, gym_hil" || { echo "[setup] install failed" >&2; exit 1; }
echo "$WANT" > "$STAMP"
echo "[setup] done"
