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
#   deploy/build-images.sh && docker-compose -f deploy/compose.yaml up -d --scale actor=4
#
# Health checks use the binaries themselves (grpc.health.v1). Actors on other hosts join with
# `actor --learner-addr http://LEARNER_HOST:50051` once the advertised URL is one they reach
# (`[training] advertise_url` in deploy/cluster.toml) and the replay's port is published.

x-tgpo: &tgpo
  image: ${TGPO_IMAGE:-tgpo:latest}
  init: true
  restart: unless-stopped
  environment:
    RUST_LOG: ${RUST_LOG:-info}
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
    healthcheck:
      test: [CMD, replay, health, --addr, "http://127.0.0.1:50052"]
      interval: 5s
      timeout: 10s
      retries: 3
      start_period: 60s

  learner:
    <<: *tgpo
    command: [learner, --config, deploy/cluster.toml, --run-dir, /runs/cluster, --resume-or-start]
    volumes:
      - runs:/runs
    ports:
      - "${TGPO_LEARNER_PORT:-127.0.0.1:50051}:50051"
      - "${TGPO_METRICS_PORT:-127.0.0.1:9091}:9091"
    depends_on:
      replay:
        condition: service_healthy
    healthcheck:
      test: [CMD, learner, health, --addr, "http://127.0.0.1:50051"]
      interval: 5s
      timeout: 10s
      retries: 3
      start_period: 60s

  actor:
    <<: *tgpo
    command: [actor, --learner-addr, "http://learner:50051", --transport, grpc]
    scale: 2
    depends_on:
      learner:
        condition: service_healthy

  actor-shm:
    <<: *tgpo
    command: [actor, --learner-addr, "http://learner:50051", --transport, shm]
    ipc: "service:ipc"
    volumes:
      - iceoryx:/tmp/iceoryx2
    depends_on:
      learner:
        condition: service_healthy

  evaluator:
    <<: *tgpo
    command: [actor, --learner-addr, "http://learner:50051", --evaluator]
    depends_on:
      learner:
        condition: service_healthy

volumes:
  replay-data:
  runs:
  iceoryx:
