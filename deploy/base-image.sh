#!/usr/bin/env bash
# Makes the base image the Dockerfile builds on, from Debian's packages alone (no registry):
# debootstrap a minimal Debian bookworm into a folder, then `docker import` it.
#
#   deploy/base-image.sh [TAG]      default TAG: tgpo-base:bookworm
#
# On a machine with a registry, skip this and build with --build-arg BASE=debian:bookworm-slim.
# Needs root (debootstrap) and installs debootstrap from Debian's packages when it is missing.
# Does nothing when the image already exists (TGPO_REBUILD_BASE=1 forces a rebuild).
set -euo pipefail
tag="${1:-tgpo-base:bookworm}"
mirror="${DEBIAN_MIRROR:-http://deb.debian.org/debian}"

if [[ "${TGPO_REBUILD_BASE:-0}" != 1 ]] && docker image inspect "$tag" >/dev/null 2>&1; then
  echo "base image $tag exists"
  exit 0
fi
if ! command -v debootstrap >/dev/null; then
  echo "installing debootstrap (Debian package)"
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null
fi
root="$(mktemp -d /tmp/tgpo-base.XXXXXX)"
trap 'rm -rf "$root"' EXIT
# minbase: dpkg, apt, coreutils, bash; ca-certificates for TLS to other hosts; tini reaps
# zombies and forwards signals as PID 1.
debootstrap --variant=minbase --include=ca-certificates,tini bookworm "$root" "$mirror"
rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
tar -C "$root" -c . | docker import \
  --change 'ENV LANG=C.UTF-8' \
  --change 'CMD ["/bin/bash"]' \
  - "$tag"
echo "base image $tag built ($(docker image inspect -f '{{.Size}}' "$tag") bytes)"
