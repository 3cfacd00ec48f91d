# The learner: trains from the replay, its run folder (checkpoint sets, logs, the kept policy)
# on its volume; rescheduled or restarted, it resumes from the newest complete checkpoint set.
apiVersion: v1
kind: Service
metadata:
  name: learner
  labels: {app.kubernetes.io/name: learner, app.kubernetes.io/part-of: tgpo}
spec:
  # Headless: `learner` names the pod (the advertised `https://learner:50051`, the certificate's
  # name). The name resolves while the learner is not ready, so that actors keep reporting
  # and buffering while the replay is away (readiness below).
  clusterIP: None
  publishNotReadyAddresses: true
  selector: {app.kubernetes.io/name: learner, app.kubernetes.io/part-of: tgpo}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc}
    - {name: metrics, port: 9091, targetPort: metrics}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: tgpo-learner
  labels: {app.kubernetes.io/name: learner, app.kubernetes.io/part-of: tgpo}
spec:
  serviceName: learner
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: learner, app.kubernetes.io/part-of: tgpo}
  template:
    metadata:
      labels: {app.kubernetes.io/name: learner, app.kubernetes.io/part-of: tgpo}
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9091"
    spec:
      # A checkpoint set is written on SIGTERM before the learner exits.
      terminationGracePeriodSeconds: 60
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: learner
          image: tgpo
          # --insecure: the metrics (plain HTTP, no token) bind the pod's address; the
          # NetworkPolicy admits only the cluster's pods. gRPC keeps its token and mutual TLS.
          command: [learner, --config, deploy/cluster.toml, --run-dir, /runs/cluster, --resume-or-start, --insecure]
          env:
            - {name: RUST_LOG, value: info}
            - {name: TGPO_TOKEN_FILE, value: /secrets/token}
            - {name: TGPO_TLS_CA, value: /secrets/ca.pem}
            - {name: TGPO_TLS_CERT, value: /secrets/self.pem}
            - {name: TGPO_TLS_KEY, value: /secrets/self.key}
          ports:
            - {name: grpc, containerPort: 50051}
            - {name: metrics, containerPort: 9091}
          resources:
            requests: {cpu: "2", memory: 2Gi}
            limits: {memory: 4Gi}
          startupProbe:
            # Resuming reads a checkpoint set: up to 2 minutes to answer.
            exec: {command: [learner, health, --addr, "https://127.0.0.1:50051"]}
            periodSeconds: 5
            failureThreshold: 24
          livenessProbe:
            exec: {command: [learner, health, --addr, "https://127.0.0.1:50051"]}
            periodSeconds: 10
            timeoutSeconds: 10
            failureThreshold: 3
          readinessProbe:
            # tgpo.v1.Learner is NOT_SERVING while the standalone replay is away or the run is
            # ending: training cannot go on.
            exec: {command: [learner, health, --addr, "https://127.0.0.1:50051", --service, tgpo.v1.Learner]}
            periodSeconds: 5
            timeoutSeconds: 10
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: runs, mountPath: /runs}
            - {name: secrets, mountPath: /secrets, readOnly: true}
            - {name: tmp, mountPath: /tmp}
      volumes:
        - name: secrets
          secret: {secretName: tgpo-learner, defaultMode: 0440}
        - {name: tmp, emptyDir: {}}
  volumeClaimTemplates:
    - metadata:
        name: runs
      spec:
        accessModes: [ReadWriteOnce]
        # checkpoints_kept = 3 checkpoint sets (the tables are the replay's own, on its
        # volume), the logs and figures of the run folder.
        resources: {requests: {storage: 5Gi}}
