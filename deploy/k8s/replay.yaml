# `replay serve`: one table per phase, checkpointed to its volume, and the shared-memory actor
# in the same pod (a pod's containers share one IPC namespace and /dev/shm, as compose.yaml's
# ipc container gives them): a restarted replay container and the running actor still meet.
apiVersion: v1
kind: Service
metadata:
  name: replay
  labels: {app.kubernetes.io/name: replay, app.kubernetes.io/part-of: tgpo}
spec:
  # Headless: `replay` names the pod itself (the learner's `replay_url`, the certificate's name).
  clusterIP: None
  # The name resolves while the replay is not ready (shared-memory ingest restarting): gRPC
  # inserts still work then.
  publishNotReadyAddresses: true
  selector: {app.kubernetes.io/name: replay, app.kubernetes.io/part-of: tgpo}
  ports:
    - {name: grpc, port: 50052, targetPort: grpc}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: tgpo-replay
  labels: {app.kubernetes.io/name: replay, app.kubernetes.io/part-of: tgpo}
spec:
  serviceName: replay
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: replay, app.kubernetes.io/part-of: tgpo}
  template:
    metadata:
      labels: {app.kubernetes.io/name: replay, app.kubernetes.io/part-of: tgpo}
    spec:
      terminationGracePeriodSeconds: 60
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: replay
          image: tgpo
          command: [replay, serve, --config, deploy/cluster.toml, --checkpoint, /data/replay.ckpt]
          env:
            - {name: RUST_LOG, value: info}
            - {name: TGPO_TOKEN_FILE, value: /secrets/token}
            - {name: TGPO_TLS_CA, value: /secrets/ca.pem}
            - {name: TGPO_TLS_CERT, value: /secrets/self.pem}
            - {name: TGPO_TLS_KEY, value: /secrets/self.key}
          ports:
            - {name: grpc, containerPort: 50052}
          resources:
            # Two tables of replay.capacity = 1,000,000 rows at 272 bytes: 0.54 GB.
            requests: {cpu: 500m, memory: 1Gi}
            limits: {memory: 2Gi}
          startupProbe:
            exec: {command: [replay, health, --addr, "https://127.0.0.1:50052"]}
            periodSeconds: 5
            failureThreshold: 24
          livenessProbe:
            exec: {command: [replay, health, --addr, "https://127.0.0.1:50052"]}
            periodSeconds: 10
            timeoutSeconds: 10
            failureThreshold: 3
          readinessProbe:
            # NOT_SERVING while the shared-memory ingest restarts.
            exec: {command: [replay, health, --addr, "https://127.0.0.1:50052", --service, tgpo.v1.Replay]}
            periodSeconds: 5
            timeoutSeconds: 10
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: data, mountPath: /data}
            - {name: secrets, mountPath: /secrets, readOnly: true}
            - {name: shm, mountPath: /dev/shm}
            - {name: tmp, mountPath: /tmp}
        - name: actor-shm
          image: tgpo
          command: [actor, --learner-addr, "https://learner:50051", --transport, shm]
          env:
            - {name: RUST_LOG, value: info}
            - {name: TGPO_TOKEN_FILE, value: /secrets/token}
            - {name: TGPO_TLS_CA, value: /secrets/ca.pem}
            - {name: TGPO_TLS_CERT, value: /secrets/self.pem}
            - {name: TGPO_TLS_KEY, value: /secrets/self.key}
          resources:
            requests: {cpu: "1", memory: 256Mi}
            limits: {memory: 512Mi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: actor-secrets, mountPath: /secrets, readOnly: true}
            - {name: shm, mountPath: /dev/shm}
            - {name: tmp, mountPath: /tmp}
      volumes:
        - name: secrets
          secret: {secretName: tgpo-replay, defaultMode: 0440}
        - name: actor-secrets
          secret: {secretName: tgpo-actor, defaultMode: 0440}
        - name: shm
          emptyDir: {medium: Memory, sizeLimit: 512Mi}
        - {name: tmp, emptyDir: {}}   # both containers' /tmp, iceoryx2's files in it
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: [ReadWriteOnce]
        # A checkpoint of both tables (0.54 GB) and the one being written beside it.
        resources: {requests: {storage: 4Gi}}
