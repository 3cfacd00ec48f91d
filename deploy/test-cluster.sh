#!/usr/bin/env bash
# The cluster test: builds the images here (deploy/build-images.sh), then runs
# deploy/cluster_test.py against `docker-compose -p tgpo-test -f deploy/compose.yaml`: a replay,
# a learner and three actors (two over gRPC, one over shared memory across containers), through
# an actor kill, a replay restart, a learner SIGKILL and resume, and a 30 s network partition.
# Prints one JSON line (recovery seconds per fault, accounting); exits non-zero on a failure.
#
#   deploy/test-cluster.sh            TGPO_KEEP_CLUSTER=1 leaves the cluster up afterwards
set -euo pipefail
cd "$(dirname "$0")/.."
deploy/make-certs.sh >/dev/null   # deploy/secrets: CA, certificates, tokens (kept if present)
deploy/build-images.sh
python3 -c 'import grpc, grpc_tools, grpc_health' 2>/dev/null \
  || python3 -m pip install -q -r tests/python/requirements.txt
exec python3 deploy/cluster_test.py
