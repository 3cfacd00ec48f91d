#!/usr/bin/env python3
"""The strongest check of deploy/k8s that runs without a Kubernetes cluster (docs/CLUSTERS.md).

    python3 deploy/k8s/check.py [KUSTOMIZATION_DIR]     default: deploy/k8s

1. Render: a copy of the directory gets credentials from deploy/make-certs.sh, and
   `kubectl kustomize` renders it (Secrets generated, their hashed names put in the pods).
2. Schema: every object against the Kubernetes API types of KUBERNETES_VERSION, strict
   (an unknown field is an error), with the `kubernetes-validate` package.
3. References: what the API server would accept but the cluster would trip on: Secrets that
   do not exist or lack a file the program reads, Services whose selector or port meets no pod,
   probes on ports the container does not open, a NetworkPolicy that leaves out a pod or a
   port, URLs in deploy/cluster.toml and the actors' commands that name no Service, names the
   certificates do not carry.

Prints one line per object and per check; exits 1 on the first list of problems.
"""

import base64
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path
from urllib.parse import urlparse

import kubernetes_validate
import yaml

KUBERNETES_VERSION = "1.32.0"
ROOT = Path(__file__).resolve().parents[2]
PART_OF = ("app.kubernetes.io/part-of", "tgpo")
BINARIES = {"learner", "actor", "replay"}
# The files a tgpo program reads from /secrets: the env of every container, and
# deploy/cluster.toml's [security] for the servers.
CLIENT_FILES = {"token", "ca.pem", "self.pem", "self.key"}
SERVER_FILES = CLIENT_FILES | {"admin-token", "evaluator-token"}


def render(src: Path) -> list[dict]:
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp) / "k8s"
        shutil.copytree(src, work, ignore=shutil.ignore_patterns("secrets"))
        subprocess.run([str(ROOT / "deploy/make-certs.sh"), str(work / "secrets")], check=True,
                       stdout=subprocess.DEVNULL)
        out = subprocess.run(["kubectl", "kustomize", str(work)], check=True, capture_output=True,
                             text=True).stdout
    return [d for d in yaml.safe_load_all(out) if d]


def pods(objs):
    """(workload, pod template) for every workload."""
    for o in objs:
        if o["kind"] in ("Deployment", "StatefulSet"):
            yield o, o["spec"]["template"]


def selects(selector: dict, labels: dict) -> bool:
    return all(labels.get(k) == v for k, v in selector.items())


def container_ports(tmpl) -> dict:
    return {p.get("name", str(p["containerPort"])): p["containerPort"]
            for c in tmpl["spec"]["containers"] for p in c.get("ports", [])}


def check_secrets(objs, problems):
    secrets = {o["metadata"]["name"]: set(o["data"]) for o in objs if o["kind"] == "Secret"}
    for w, tmpl in pods(objs):
        volumes = {v["name"]: v for v in tmpl["spec"].get("volumes", [])}
        volumes |= {v["metadata"]["name"]: v for v in w["spec"].get("volumeClaimTemplates", [])}
        for c in tmpl["spec"]["containers"]:
            server = c["command"][0] in ("learner", "replay") and c["command"][1:2] != ["health"]
            for m in c.get("volumeMounts", []):
                v = volumes.get(m["name"])
                if v is None:
                    problems.append(f"{w['metadata']['name']}/{c['name']}: mounts {m['name']!r}, no such volume")
                    continue
                if "secret" not in v or m["mountPath"] != "/secrets":
                    continue
                name = v["secret"]["secretName"]
                want = SERVER_FILES if server and c["name"] != "actor-shm" else CLIENT_FILES
                if name not in secrets:
                    problems.append(f"{w['metadata']['name']}/{c['name']}: Secret {name!r} does not exist")
                elif missing := want - secrets[name]:
                    problems.append(f"{w['metadata']['name']}/{c['name']}: Secret {name} lacks {sorted(missing)}")
            env = {e["name"]: e["value"] for e in c.get("env", [])}
            for key in ("TGPO_TOKEN_FILE", "TGPO_TLS_CA", "TGPO_TLS_CERT", "TGPO_TLS_KEY"):
                if not env.get(key, "").startswith("/secrets/"):
                    problems.append(f"{w['metadata']['name']}/{c['name']}: {key} is not a file in /secrets")


def check_services(objs, problems):
    templates = list(pods(objs))
    services = {o["metadata"]["name"]: o for o in objs if o["kind"] == "Service"}
    for name, s in services.items():
        matched = [(w, t) for w, t in templates if selects(s["spec"]["selector"], t["metadata"]["labels"])]
        if len(matched) != 1:
            problems.append(f"Service {name}: its selector meets {len(matched)} workloads, not 1")
            continue
        ports = container_ports(matched[0][1])
        for p in s["spec"]["ports"]:
            if p["targetPort"] not in ports and p["targetPort"] not in ports.values():
                problems.append(f"Service {name}: targetPort {p['targetPort']} is no container port")
    for w, _ in templates:
        if w["kind"] == "StatefulSet" and services.get(w["spec"]["serviceName"], {}).get("spec", {}).get("clusterIP") != "None":
            problems.append(f"{w['metadata']['name']}: serviceName {w['spec']['serviceName']!r} is no headless Service")
    return services


def check_probes(objs, problems):
    for w, tmpl in pods(objs):
        ports = set(container_ports(tmpl).values())
        for c in tmpl["spec"]["containers"]:
            if c["command"][0] not in BINARIES:
                problems.append(f"{c['name']}: runs {c['command'][0]!r}, not one of the image's programs")
            for kind in ("startupProbe", "livenessProbe", "readinessProbe"):
                cmd = c.get(kind, {}).get("exec", {}).get("command")
                if cmd is None:
                    continue
                if cmd[0] not in BINARIES or cmd[1] != "health":
                    problems.append(f"{c['name']}.{kind}: {cmd} is not a tgpo health check")
                port = urlparse(cmd[cmd.index("--addr") + 1]).port
                if port not in ports:
                    problems.append(f"{c['name']}.{kind}: port {port} is not opened by the pod ({sorted(ports)})")


def check_network_policy(objs, services, problems):
    (policy,) = [o for o in objs if o["kind"] == "NetworkPolicy"]
    spec = policy["spec"]
    for w, tmpl in pods(objs):
        if not selects(spec["podSelector"]["matchLabels"], tmpl["metadata"]["labels"]):
            problems.append(f"NetworkPolicy leaves {w['metadata']['name']} out")
    admitted = {p["port"] for rule in spec["ingress"] for p in rule["ports"]}
    for name, s in services.items():
        for p in s["spec"]["ports"]:
            if p["port"] not in admitted:
                problems.append(f"NetworkPolicy admits no traffic to {name}:{p['port']}")
    sources = [f["podSelector"]["matchLabels"] for rule in spec["ingress"] for f in rule["from"]]
    if sources != [dict([PART_OF])]:
        problems.append(f"NetworkPolicy admits {sources}, not only the cluster's pods")


def sans(pem: bytes) -> set[str]:
    """The DNS names a certificate carries."""
    out = subprocess.run(["openssl", "x509", "-noout", "-ext", "subjectAltName"], input=pem,
                         capture_output=True, check=True).stdout.decode()
    return {n.strip()[4:] for n in out.replace("\n", ",").split(",") if n.strip().startswith("DNS:")}


def served_certificate(objs, service) -> bytes:
    """self.pem of the server container behind a Service (the first container of its pod)."""
    secrets = {o["metadata"]["name"]: o["data"] for o in objs if o["kind"] == "Secret"}
    for _, tmpl in pods(objs):
        if selects(service["spec"]["selector"], tmpl["metadata"]["labels"]):
            volumes = {v["name"]: v for v in tmpl["spec"]["volumes"]}
            server = tmpl["spec"]["containers"][0]
            (mount,) = [m for m in server["volumeMounts"] if m["mountPath"] == "/secrets"]
            return base64.b64decode(secrets[volumes[mount["name"]]["secret"]["secretName"]]["self.pem"])
    raise KeyError(service["metadata"]["name"])


def check_urls(objs, services, problems):
    cfg = tomllib.loads((ROOT / "deploy/cluster.toml").read_text())
    urls = [cfg["training"]["advertise_url"], cfg["training"]["replay_url"]]
    for _, tmpl in pods(objs):
        for c in tmpl["spec"]["containers"]:
            if "--learner-addr" in c["command"]:
                urls.append(c["command"][c["command"].index("--learner-addr") + 1])
    for url in urls:
        u = urlparse(url)
        s = services.get(u.hostname)
        if s is None:
            problems.append(f"{url}: {u.hostname!r} is no Service")
            continue
        if u.port not in {p["port"] for p in s["spec"]["ports"]}:
            problems.append(f"{url}: Service {u.hostname} has no port {u.port}")
        names = sans(served_certificate(objs, s))
        if u.scheme != "https" or u.hostname not in names:
            problems.append(f"{url}: not TLS to a name its server's certificate carries ({sorted(names)})")


def main() -> int:
    src = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "deploy/k8s"
    objs = render(src)
    problems = []
    for o in objs:
        try:
            kubernetes_validate.validate(o, KUBERNETES_VERSION, strict=True)
            print(f"schema {KUBERNETES_VERSION} strict: {o['kind']}/{o['metadata']['name']} ok")
        except kubernetes_validate.ValidationError as e:
            problems.append(f"{o['kind']}/{o['metadata']['name']}: {e.message} at {'.'.join(map(str, e.path))}")
    check_secrets(objs, problems)
    services = check_services(objs, problems)
    check_probes(objs, problems)
    check_network_policy(objs, services, problems)
    check_urls(objs, services, problems)
    hpa = [o for o in objs if o["kind"] == "HorizontalPodAutoscaler"]
    for h in hpa:
        target = [w for w, _ in pods(objs) if w["metadata"]["name"] == h["spec"]["scaleTargetRef"]["name"]]
        if not target or not all("cpu" in c.get("resources", {}).get("requests", {})
                                 for c in target[0]["spec"]["template"]["spec"]["containers"]):
            problems.append(f"HPA {h['metadata']['name']}: its target does not exist or requests no CPU")
    for p in problems:
        print(f"problem: {p}")
    kinds = sorted({o["kind"] for o in objs})
    print(f"{len(objs)} objects ({', '.join(kinds)}): {len(problems)} problems")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
