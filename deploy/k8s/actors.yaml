# Actors over gRPC (scale them: `kubectl scale deployment/tgpo-actor --replicas=N`, or let the
# autoscaler below) and the evaluator actor, which validates each new policy.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: tgpo-actor
  labels: {app.kubernetes.io/name: actor, app.kubernetes.io/part-of: tgpo}
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: actor, app.kubernetes.io/part-of: tgpo}
  strategy:
    # A rolling update replaces a quarter at a time; an actor finishes its episode and sends
    # it on SIGTERM, so the learner trains throughout.
    type: RollingUpdate
    rollingUpdate: {maxUnavailable: 25%, maxSurge: 25%}
  template:
    metadata:
      labels: {app.kubernetes.io/name: actor, app.kubernetes.io/part-of: tgpo}
    spec:
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: actor
          image: tgpo
          command: [actor, --learner-addr, "https://learner:50051", --transport, grpc]
          env:
            - {name: RUST_LOG, value: info}
            - {name: TGPO_TOKEN_FILE, value: /secrets/token}
            - {name: TGPO_TLS_CA, value: /secrets/ca.pem}
            - {name: TGPO_TLS_CERT, value: /secrets/self.pem}
            - {name: TGPO_TLS_KEY, value: /secrets/self.key}
          resources:
            # One simulation per actor: a core while it steps.
            requests: {cpu: "1", memory: 128Mi}
            limits: {memory: 512Mi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: secrets, mountPath: /secrets, readOnly: true}
            - {name: tmp, mountPath: /tmp}
      volumes:
        - name: secrets
          secret: {secretName: tgpo-actor, defaultMode: 0440}
        - {name: tmp, emptyDir: {}}
---
# Actors step flat out while the replay takes their transitions, and wait on its
# sample-to-insert limit when the learner is behind: their CPU says which. Above 80 % of a
# core the autoscaler adds actors, below it (the learner is the limit) it takes them away.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: tgpo-actor
  labels: {app.kubernetes.io/name: actor, app.kubernetes.io/part-of: tgpo}
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: tgpo-actor}
  minReplicas: 2
  maxReplicas: 32
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 80}
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: tgpo-evaluator
  labels: {app.kubernetes.io/name: evaluator, app.kubernetes.io/part-of: tgpo}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: evaluator, app.kubernetes.io/part-of: tgpo}
  strategy: {type: Recreate}
  template:
    metadata:
      labels: {app.kubernetes.io/name: evaluator, app.kubernetes.io/part-of: tgpo}
    spec:
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: evaluator
          image: tgpo
          command: [actor, --learner-addr, "https://learner:50051", --evaluator]
          env:
            - {name: RUST_LOG, value: info}
            - {name: TGPO_TOKEN_FILE, value: /secrets/token}
            - {name: TGPO_TLS_CA, value: /secrets/ca.pem}
            - {name: TGPO_TLS_CERT, value: /secrets/self.pem}
            - {name: TGPO_TLS_KEY, value: /secrets/self.key}
          resources:
            requests: {cpu: "1", memory: 128Mi}
            limits: {memory: 512Mi}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: [ALL]}
          volumeMounts:
            - {name: secrets, mountPath: /secrets, readOnly: true}
            - {name: tmp, mountPath: /tmp}
      volumes:
        - name: secrets
          secret: {secretName: tgpo-evaluator, defaultMode: 0440}
        - {name: tmp, emptyDir: {}}
