#!/usr/bin/env bash
# What the tests need beyond cargo, installed by the project: Python packages for the foreign
# clients (grpcio, onnxruntime, websocket-client) and the Kubernetes manifests' check
# (kubernetes-validate: tests/python/requirements.txt), Chromium, Debian's package, for the
# dashboard's browser test (tests/tests/dashboard.rs), and kubectl where it is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
python3 -m pip install --quiet --disable-pip-version-check -r tests/python/requirements.txt
# Debian's packages: Chromium, and kubectl (its kustomize renders deploy/k8s for
# tests/tests/k8s.rs) where none is installed.
packages=()
command -v chromium >/dev/null 2>&1 || packages+=(chromium)
command -v kubectl >/dev/null 2>&1 || packages+=(kubernetes-client)
if [ ${#packages[@]} -gt 0 ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo=sudo
  $sudo apt-get update -q
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -q "${packages[@]}"
fi
