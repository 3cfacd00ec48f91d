# A tgpo cluster on one Docker host (README, "Clusters"):
#   ipc        holds the IPC namespace and /dev/shm that replay and actor-shm share (so that a
#              restarted replay and a running shared-memory actor still meet)
#   replay     `replay serve`, tables checkpointed to the replay-data volume
#   learner    trains from that replay; run folder (checkpoint sets, logs) in the runs volume;
#              restarted, it resumes from the newest complete checkpoint set
#   actor      actors over gRPC on the compose network (`--scale actor=N`)
#   actor-shm  an actor in the replay's IPC namespace: transitions over shared memory
#   evaluator  validates each new policy; the learner keeps the best
#
#   deploy/make-certs.sh && deploy/build-images.sh && docker-compose -f deploy/compose.yaml up -d --scale actor=4
#
# Every service speaks mutual TLS and wants the cluster token (docs/SECURITY.md): the files
# come from deploy/make-certs.sh (deploy/secrets/, kept out of git) and are mounted read-only
# at /secrets, each container's own certificate as self.pem. Health checks use the binaries
# themselves (grpc.health.v1, open without a token, over TLS). Actors on other hosts join with
# `actor --learner-addr https://LEARNER_HOST:50051 --tls-ca ca.pem --tls-cert C --tls-key K
# --token-file token` once the advertised URL is one they reach (`[training] advertise_url` in
# deploy/cluster.toml), its name is in the learner's certificate, and the replay's port is
# published.

x-tgpo: &tgpo
  image: ${TGPO_IMAGE:-tgpo:latest}
  init: true
  restart: unless-stopped
  environment:
    RUST_LOG: ${RUST_LOG:-info}
    # What every tgpo client in the container presents (actors, health checks, `learner status`).
    TGPO_TOKEN_FILE: /secrets/token
    TGPO_TLS_CA: /secrets/ca.pem
    TGPO_TLS_CERT: /secrets/self.pem
    TGPO_TLS_KEY: /secrets/self.key
  stop_grace_period: 60s

services:
  ipc:
    <<: *tgpo
    command: [sleep, infinity]
    ipc: shareable
    shm_size: 512m

  replay:
    <<: *tgpo
    command: [replay, serve, --config, deploy/cluster.toml, --checkpoint, /data/replay.ckpt]
    ipc: "service:ipc"
    volumes:
      - replay-data:/data
      - iceoryx:/tmp/iceoryx2
      - ${TGPO_SECRETS:-./secrets}/ca.pem:/secrets/ca.pem:ro
      - ${TGPO_SECRETS:-./secrets}/token:/secrets/token:ro
      - ${TGPO_SECRETS:-./secrets}/replay.pem:/secrets/self.pem:ro
      - ${TGPO_SECRETS:-./secrets}/replay.key:/secrets/self.key:ro
      - ${TGPO_SECRETS:-./secrets}/admin-token:/secrets/admin-token:ro
      - ${TGPO_SECRETS:-./secrets}/evaluator-token:/secrets/evaluator-token:ro
    healthcheck:
      test: [CMD, replay, health, --addr, "https://127.0.0.1:50052"]
      interval: 5s
      timeout: 10s
      retries: 3
      start_period: 60s

  learner:
    <<: *tgpo
    # --insecure: the metrics (plain HTTP, no token) bind the container's address; the port is
    # published on the host's loopback only. gRPC keeps its token and mutual TLS.
    command: [learner, --config, deploy/cluster.toml, --run-dir, /runs/cluster, --resume-or-start, --insecure]
    volumes:
      - runs:/runs
      - ${TGPO_SECRETS:-./secrets}/ca.pem:/secrets/ca.pem:ro
      - ${TGPO_SECRETS:-./secrets}/token:/secrets/token:ro
      - ${TGPO_SECRETS:-./secrets}/learner.pem:/secrets/self.pem:ro
      - ${TGPO_SECRETS:-./secrets}/learner.key:/secrets/self.key:ro
      - ${TGPO_SECRETS:-./secrets}/admin-token:/secrets/admin-token:ro
      - ${TGPO_SECRETS:-./secrets}/evaluator-token:/secrets/evaluator-token:ro
    ports:
      - "${TGPO_LEARNER_PORT:-127.0.0.1:50051}:50051"
      - "${TGPO_METRICS_PORT:-127.0.0.1:9091}:9091"
    depends_on:
      replay:
        condition: service_healthy
    healthcheck:
      test: [CMD, learner, health, --addr, "https://127.0.0.1:50051"]
      interval: 5s
      timeout: 10s
      retries: 3
      start_period: 60s

  actor:
    <<: *tgpo
    command: [actor, --learner-addr, "https://learner:50051", --transport, grpc]
    scale: 2
    volumes:
      - ${TGPO_SECRETS:-./secrets}/ca.pem:/secrets/ca.pem:ro
      - ${TGPO_SECRETS:-./secrets}/token:/secrets/token:ro
      - ${TGPO_SECRETS:-./secrets}/actor.pem:/secrets/self.pem:ro
      - ${TGPO_SECRETS:-./secrets}/actor.key:/secrets/self.key:ro
    depends_on:
      learner:
        condition: service_healthy

  actor-shm:
    <<: *tgpo
    command: [actor, --learner-addr, "https://learner:50051", --transport, shm]
    ipc: "service:ipc"
    volumes:
      - iceoryx:/tmp/iceoryx2
      - ${TGPO_SECRETS:-./secrets}/ca.pem:/secrets/ca.pem:ro
      - ${TGPO_SECRETS:-./secrets}/token:/secrets/token:ro
      - ${TGPO_SECRETS:-./secrets}/actor.pem:/secrets/self.pem:ro
      - ${TGPO_SECRETS:-./secrets}/actor.key:/secrets/self.key:ro
    depends_on:
      learner:
        condition: service_healthy

  evaluator:
    <<: *tgpo
    command: [actor, --learner-addr, "https://learner:50051", --evaluator]
    volumes:
      - ${TGPO_SECRETS:-./secrets}/ca.pem:/secrets/ca.pem:ro
      # Its token is the evaluator token: only it registers evaluators and reports validations.
      - ${TGPO_SECRETS:-./secrets}/evaluator-token:/secrets/token:ro
      - ${TGPO_SECRETS:-./secrets}/evaluator.pem:/secrets/self.pem:ro
      - ${TGPO_SECRETS:-./secrets}/evaluator.key:/secrets/self.key:ro
    depends_on:
      learner:
        condition: service_healthy

volumes:
  replay-data:
  runs:
  iceoryx:
