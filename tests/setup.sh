#!/usr/bin/env bash
# What the tests need beyond cargo, installed by the project: Python packages for the foreign
# clients (grpcio, onnxruntime, websocket-client: tests/python/requirements.txt) and Chromium,
# Debian's package, for the dashboard's browser test (tests/tests/dashboard.rs).
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
if ! command -v chromium >/dev/null 2>&1; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo=sudo
  $sudo apt-get update -q
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q chromium
fi
