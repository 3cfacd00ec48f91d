"""Weights at fleet scale (docs/CLUSTERS.md): N actors on another host id (TGPO_HOST_ID) take
their weights through the host's relay (`host`) or a stream each (`stream`); prints one JSON
line: the learner's update rate, open WatchPolicy streams, the weights egress computed from the
status (versions × blob bytes × streams), per actor, and the actors' policy lag.

    python3 tests/python/weights_fleet.py target/release host|stream N SECONDS
"""
import json, os, subprocess, sys, tempfile, time, pathlib, statistics
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from status import Learner
bin_dir, mode, n, secs = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
d = pathlib.Path(tempfile.mkdtemp())
cfg = d / "run.toml"
cfg.write_text(f'[replay]\nshm_service = "tgpo/measure/{os.getpid()}"\n[training]\nmetrics_addr = ""\nweb_addr = ""\nvalidate_every_s = 0\naddr = "127.0.0.1:50071"\n')
lf = open(d / "learner.log", "w")
learner = subprocess.Popen([f"{bin_dir}/learner", "--config", str(cfg), "--run-dir", str(d / "run")], stderr=lf, stdout=subprocess.DEVNULL)
time.sleep(3)
env = dict(os.environ, TGPO_HOST_ID="measurehost")
url = "http://127.0.0.1:50071"
procs = []
if mode == "host":
    procs.append(subprocess.Popen([f"{bin_dir}/actor", "--learner-addr", url, "--relay"], env=env, stderr=open(d / "relay.log", "w")))
for i in range(n):
    procs.append(subprocess.Popen([f"{bin_dir}/actor", "--learner-addr", url, "--weights", mode, "--transport", "grpc"], env=env, stderr=open(d / f"a{i}.log", "w")))
q = Learner("127.0.0.1:50071")
# warm up until training publishes
t0 = time.time()
while time.time() - t0 < 120:
    s = q.query()["status"]
    if int(s.get("policyVersion", 0)) > 100:
        break
    time.sleep(1)
samples = []
start = time.time(); v0 = int(q.query()["status"]["policyVersion"])
while time.time() - start < secs:
    s = q.query()["status"]
    lags = [int(a.get("policyLagVersions", 0)) for a in s.get("actors", []) if a.get("role") == "train"]
    samples.append((int(s.get("watchStreams", 0)), lags))
    time.sleep(1)
v1 = int(q.query()["status"]["policyVersion"]); el = time.time() - start
learner.terminate(); learner.wait(60)
for p in procs:
    p.wait(60)
versions_per_s = (v1 - v0) / el / 10  # weights_every = 10: a version per 10 updates
lags = [l for _, ls in samples for l in ls]
streams = statistics.median(w for w, _ in samples)
blob = len((pathlib.Path(__file__).resolve().parents[2] / "assets/policies/default.safetensors").read_bytes())
print(json.dumps({"mode": mode, "actors": n, "seconds": round(el, 1), "updates_per_s": round((v1 - v0) / el, 1),
    "versions_per_s": round(versions_per_s, 2), "watch_streams": streams,
    "weights_egress_bytes_per_s": round(versions_per_s * blob * streams), "per_actor_bytes_per_s": round(versions_per_s * blob * streams / n),
    "policy_lag_versions_median": statistics.median(lags) if lags else None, "policy_lag_versions_p90": sorted(lags)[int(0.9 * len(lags))] if lags else None}))
