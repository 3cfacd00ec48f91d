#!/usr/bin/env bash
# Builds the tgpo image: the base image if it is missing (deploy/base-image.sh), the release
# binaries (cargo), then `docker build` on a staged context (stripped binaries, assets,
# deploy/cluster.toml).
#
#   deploy/build-images.sh [TAG]     default TAG: tgpo:latest
#   BASE=debian:bookworm-slim deploy/build-images.sh   where a registry can be reached
set -euo pipefail
cd "$(dirname "$0")/.."
tag="${1:-tgpo:latest}"
base="${BASE:-tgpo-base:bookworm}"
if [[ "$base" == tgpo-base:* ]]; then
  deploy/base-image.sh "$base"
fi
cargo build --release --bin learner --bin actor --bin replay
ctx=target/docker-context
rm -rf "$ctx"
mkdir -p "$ctx/bin" "$ctx/deploy"
for b in learner actor replay; do
  objcopy --strip-debug "target/release/$b" "$ctx/bin/$b"
done
cp -r assets "$ctx/assets"
cp deploy/cluster.toml "$ctx/deploy/"
docker build -q -f deploy/Dockerfile --build-arg BASE="$base" -t "$tag" "$ctx" >/dev/null
echo "image $tag built ($(docker image inspect -f '{{.Size}}' "$tag") bytes, base $base)"
