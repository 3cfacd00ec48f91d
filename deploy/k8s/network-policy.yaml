# Only the cluster's own pods reach its ports, and its pods reach only each other and DNS:
# the tokens and mutual TLS still guard every gRPC call (docs/SECURITY.md), this keeps the rest
# of the Kubernetes cluster off them (the learner's plain-HTTP metrics included). A Prometheus in
# another namespace needs a rule of its own here.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: tgpo-cluster-only
  labels: {app.kubernetes.io/part-of: tgpo}
spec:
  podSelector:
    matchLabels: {app.kubernetes.io/part-of: tgpo}
  policyTypes: [Ingress, Egress]
  ingress:
    - from:
        - podSelector:
            matchLabels: {app.kubernetes.io/part-of: tgpo}
      ports:
        - {protocol: TCP, port: 50051}
        - {protocol: TCP, port: 50052}
        - {protocol: TCP, port: 9091}
  egress:
    - to:
        - podSelector:
            matchLabels: {app.kubernetes.io/part-of: tgpo}
      ports:
        - {protocol: TCP, port: 50051}
        - {protocol: TCP, port: 50052}
    - to:
        - namespaceSelector: {}
          podSelector:
            matchLabels: {k8s-app: kube-dns}
      ports:
        - {protocol: UDP, port: 53}
        - {protocol: TCP, port: 53}
