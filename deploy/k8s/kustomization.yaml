# The tgpo cluster on Kubernetes (docs/CLUSTERS.md, "Kubernetes"): the compose cluster's
# services as a replay StatefulSet (with the shared-memory actor beside it in its pod), a
# learner StatefulSet, actor and evaluator Deployments, Secrets made from deploy/make-certs.sh's
# files, and a NetworkPolicy that admits only the cluster's own pods.
#
#   deploy/make-certs.sh deploy/k8s/secrets            # CA, certificates, tokens (kept out of git)
#   kubectl apply -k deploy/k8s                         # after setting the image below
#   kubectl scale deployment/tgpo-actor --replicas=8    # or let the HorizontalPodAutoscaler
#
# Checked here by deploy/k8s/check.py (render, schema, references); no cluster was run.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - replay.yaml
  - learner.yaml
  - actors.yaml
  - network-policy.yaml
# deploy/build-images.sh makes tgpo:latest; push it where the cluster's nodes pull from, and
# name it here (or `kustomize edit set image tgpo=REGISTRY/tgpo:TAG`).
images:
  - name: tgpo
    newName: tgpo
    newTag: latest
# One Secret per role, each pod's own certificate as self.pem (as compose.yaml mounts them);
# the name gets a hash of the contents, so new credentials roll the pods that use them.
secretGenerator:
  - name: tgpo-replay
    files:
      - ca.pem=secrets/ca.pem
      - token=secrets/token
      - self.pem=secrets/replay.pem
      - self.key=secrets/replay.key
      - admin-token=secrets/admin-token
      - evaluator-token=secrets/evaluator-token
  - name: tgpo-learner
    files:
      - ca.pem=secrets/ca.pem
      - token=secrets/token
      - self.pem=secrets/learner.pem
      - self.key=secrets/learner.key
      - admin-token=secrets/admin-token
      - evaluator-token=secrets/evaluator-token
  - name: tgpo-actor
    files:
      - ca.pem=secrets/ca.pem
      - token=secrets/token
      - self.pem=secrets/actor.pem
      - self.key=secrets/actor.key
  - name: tgpo-evaluator
    files:
      - ca.pem=secrets/ca.pem
      # The evaluator's token: only it registers evaluators and reports validations.
      - token=secrets/evaluator-token
      - self.pem=secrets/evaluator.pem
      - self.key=secrets/evaluator.key
