#!/usr/bin/env python3
"""The cluster test (run by deploy/test-cluster.sh, which builds the images first).

Starts deploy/compose.yaml as project `tgpo-test`: replay, learner, two actors over gRPC on the
compose network and one over shared memory in the replay's IPC namespace. Checks through the
learner's status service that updates and episodes advance, then in turn:
  1. kills an actor container (SIGKILL);
  2. stops the replay container (SIGTERM: it checkpoints) and starts it again;
  3. SIGKILLs the learner container and starts it again (it resumes: --resume-or-start);
  4. disconnects one gRPC actor from the network for 30 s and reconnects it.
After each: updates advance again, no container but the faulted one restarted or exited, and
the accounting holds (after the replay's restart, each actor's rows in the restored tables lie
between what it had acknowledged and that plus what it counted lost unacknowledged). Prints
one JSON line: the seconds from each fault (or its end) until updates advance again.
"""
import json
import os
import pathlib
import subprocess
import sys
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests" / "python"))
import status as status_client  # noqa: E402

PROJECT = "tgpo-test"
PORT = os.environ.get("TGPO_TEST_PORT", "50061")
ENV = dict(os.environ, TGPO_LEARNER_PORT=f"127.0.0.1:{PORT}", TGPO_METRICS_PORT="127.0.0.1:0")
SECRETS = pathlib.Path(os.environ.get("TGPO_SECRETS", ROOT / "deploy" / "secrets"))
COMPOSE = ["docker-compose", "-p", PROJECT, "-f", str(ROOT / "deploy" / "compose.yaml")]
failures = []


def run(*args, check=True):
    r = subprocess.run(args, env=ENV, capture_output=True, text=True)
    if check and r.returncode != 0:
        raise RuntimeError(f"{' '.join(args)}: {r.stderr.strip()}")
    return r.stdout.strip()


def compose(*args, check=True):
    return run(*COMPOSE, *args, check=check)


def log(msg):
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def check(ok, what):
    log(("ok   " if ok else "FAIL ") + what)
    if not ok:
        failures.append(what)


class Cluster:
    def __init__(self):
        self.client = None
        self.seen = {}  # actor id -> its latest ActorStatus (dict)

    def status(self):
        """The learner's status and health, or None while it does not answer."""
        try:
            if self.client is None:
                # Mutual TLS and the cluster token, as every client of the cluster.
                s = SECRETS
                self.client = status_client.Learner(
                    f"127.0.0.1:{PORT}",
                    token=(s / "token").read_text().strip(),
                    ca=str(s / "ca.pem"),
                    cert=str(s / "actor.pem"),
                    key=str(s / "actor.key"),
                )
            q = self.client.query(timeout=5)
        except Exception:  # the learner restarting, the port not yet published
            return None
        for a in q["status"].get("actors", []):
            self.seen[a.get("actorId", 0)] = a
        return q

    def updates(self):
        q = self.status()
        return None if q is None else int(q["status"].get("updates", 0))

    def wait(self, what, timeout, cond):
        end = time.time() + timeout
        while time.time() < end:
            q = self.status()
            if q is not None and cond(q):
                return q
            time.sleep(1)
        raise RuntimeError(f"timed out after {timeout} s: {what}")

    def advancing(self, since, what, timeout=180, by=30):
        """Seconds from `since` until updates pass the next value seen + `by`."""
        base = self.wait(f"{what}: the learner answering", timeout, lambda q: True)
        start = int(base["status"].get("updates", 0))
        self.wait(f"{what}: updates advancing", timeout, lambda q: int(q["status"].get("updates", 0)) >= start + by)
        return round(time.time() - since, 1)


def containers():
    """service name (with index) -> (container id, start time, running)."""
    out = {}
    for cid in compose("ps", "-q").split():
        name, started, running = run("docker", "inspect", "-f", "{{.Name}} {{.State.StartedAt}} {{.State.Running}}", cid).split()
        out[name.lstrip("/")] = (cid, started, running == "true")
    return out


def untouched(before, faulted, what):
    after = containers()
    for name, (cid, started, _) in before.items():
        if name == faulted:
            continue
        now = after.get(name)
        check(now is not None and now[1] == started and now[2], f"{what}: {name} kept running")


def training_actors(q):
    return [a for a in q["status"].get("actors", []) if a.get("role") == "train"]


def main():
    c = Cluster()
    compose("down", "-v", check=False)
    compose("up", "-d", "--scale", "actor=2", "--scale", "evaluator=0")
    t0 = time.time()
    q = c.wait(
        "three actors delivering, updates advancing",
        300,
        lambda q: len([a for a in training_actors(q) if int(a.get("transitionsAcked", 0)) > 0]) >= 3
        and int(q["status"].get("updates", 0)) >= 100,
    )
    transports = sorted(a.get("transport") for a in training_actors(q))
    check(transports == ["grpc", "grpc", "shm"], f"transports {transports}")
    # The cluster's port refuses a client without the cluster token, and one without a
    # client certificate (mutual TLS).
    import grpc

    def refused(**kw):
        try:
            status_client.Learner(f"127.0.0.1:{PORT}", **kw).query(timeout=5)
            return "answered"
        except grpc.RpcError as e:
            return e.code().name

    ca = str(SECRETS / "ca.pem")
    mtls = dict(ca=ca, cert=str(SECRETS / "actor.pem"), key=str(SECRETS / "actor.key"))
    no_token = refused(token="wrong-token-wrong-token", **mtls)
    no_cert = refused(token=(SECRETS / "token").read_text().strip(), ca=ca)
    check(no_token == "UNAUTHENTICATED", f"a wrong token: {no_token}")
    check(no_cert == "UNAVAILABLE", f"no client certificate: {no_cert}")
    log(f"refused: wrong token {no_token}, no client certificate {no_cert}")
    first = c.advancing(t0, "start", by=50)
    episodes = int(c.status()["status"].get("episodes", 0))
    check(episodes > 0, f"episodes advance ({episodes})")
    recovery = {"start_to_training_s": first}

    # 1. An actor container is killed.
    before = containers()
    victim = f"{PROJECT}_actor_1"
    t = time.time()
    run("docker", "kill", before[victim][0])
    recovery["actor_killed_s"] = c.advancing(t, "actor killed")
    c.wait("the killed actor counted lost", 90, lambda q: int(q["status"].get("actorsLost", 0)) >= 1)
    if not containers().get(victim, (0, 0, False))[2]:
        run("docker", "start", before[victim][0])  # docker kill counts as a manual stop
    untouched(before, victim, "actor killed")

    # 2. The replay restarts (SIGTERM: it checkpoints its tables, then starts from them).
    before = containers()
    compose("stop", "replay")
    q = c.wait("the learner seeing the replay away", 60, lambda q: q["status"].get("replayAway", False))
    check(q["health"]["tgpo.v1.Learner"] == "NOT_SERVING", f"health while the replay is away: {q['health']}")
    # Actors' counts settle (each reports every 0.5 s; the replay acknowledges nothing now).
    last = None
    for _ in range(30):
        time.sleep(2)
        now = {a.get("actorId", 0): (int(a.get("transitionsAcked", 0)), int(a.get("transitionsLostUnacked", 0)))
               for a in training_actors(c.status())}
        if now == last:
            break
        last = now
    t = time.time()
    compose("start", "replay")
    restored = json.loads(compose("exec", "-T", "replay", "replay", "inspect", "--checkpoint", "/data/replay.ckpt"))
    rows = {int(k): v for k, v in restored["rows_per_actor"].items()}
    for aid, (acked, lost) in sorted(last.items()):
        n = rows.get(aid, 0)
        check(acked <= n <= acked + lost, f"actor {aid}: {acked} acknowledged ≤ {n} rows restored ≤ + {lost} lost unacknowledged")
    recovery["replay_restart_s"] = c.advancing(t, "replay restarted")
    # Every actor delivers again (the shared-memory one too: its IPC namespace outlives the
    # replay container) and its buffer drains.
    c.wait("every actor delivering to the restarted replay", 120, lambda q: all(
        int(a.get("transitionsAcked", 0)) > last.get(a.get("actorId", 0), (0, 0))[0]
        and int(a.get("transitionsBuffered", 0)) == 0 for a in training_actors(q)))
    recovery["replay_restart_to_buffers_drained_s"] = round(time.time() - t, 1)
    check(c.status()["health"]["tgpo.v1.Learner"] == "SERVING", "health SERVING with the replay back")
    untouched(before, f"{PROJECT}_replay_1", "replay restarted")

    # 3. The learner is SIGKILLed and started again: it resumes from its newest complete set.
    before = containers()
    learner = f"{PROJECT}_learner_1"
    t = time.time()
    run("docker", "kill", "-s", "KILL", before[learner][0])
    time.sleep(1)  # the fault's shape: the container is down, then started (not a wait for state)
    if not containers().get(learner, (0, 0, False))[2]:
        run("docker", "start", before[learner][0])
    recovery["learner_sigkill_s"] = c.advancing(t, "learner SIGKILLed")
    q = c.wait("the actors back with the resumed learner", 120,
               lambda q: len([a for a in training_actors(q) if float(a.get("secondsSinceHeartbeat", 99)) < 3]) >= 3)
    check(int(q["status"].get("incarnation", 0)) >= 2, f"incarnation {q['status'].get('incarnation')}")
    untouched(before, learner, "learner SIGKILLed")

    # 4. A gRPC actor is cut off from the network for 30 s.
    before = containers()
    cut = f"{PROJECT}_actor_2"
    net = f"{PROJECT}_default"
    host = run("docker", "inspect", "-f", "{{.Config.Hostname}}", before[cut][0])
    cut_of = lambda q: next((a for a in training_actors(q) if a.get("hostname") == host), None)  # noqa: E731
    pre = cut_of(c.wait("the actor to cut off in the status", 60, lambda q: cut_of(q) is not None))
    run("docker", "network", "disconnect", net, before[cut][0])
    time.sleep(30)  # the partition's length, not a wait for anything
    run("docker", "network", "connect", net, before[cut][0])
    t = time.time()
    recovery["partition_end_s"] = c.advancing(t, "partition over")

    # It delivers what it kept, in order, at the pace the rate limiter admits (its share of
    # what the learner samples), then new episodes.
    def cut_back(q):
        a = cut_of(q)
        return a is not None and int(a.get("transitionsAcked", 0)) > int(pre.get("transitionsAcked", 0)) \
            and float(a.get("secondsSinceHeartbeat", 99)) < 3 and int(a.get("transitionsBuffered", 0)) == 0 \
            and a.get("transport") == "grpc"

    a = cut_of(c.wait("the cut-off actor delivering again, its buffer drained", 300, cut_back))
    recovery["partition_end_to_buffer_drained_s"] = round(time.time() - t, 1)
    log(f"cut-off actor: {a}")
    untouched(before, cut, "partition")

    final = c.status()["status"]
    accounting = {a.get("actorId", 0): {k: int(a.get(k, 0)) for k in
                  ["transitionsAcked", "transitionsLostUnacked", "transitionsDropped", "transitionsBuffered"]}
                  for a in training_actors({"status": final})}
    print(json.dumps({"recovery": recovery, "updates": int(final.get("updates", 0)),
                      "episodes": int(final.get("episodes", 0)), "actors_lost": int(final.get("actorsLost", 0)),
                      "replay_outages": int(final.get("replayOutages", 0)), "accounting": accounting,
                      "failures": failures}))
    return 0 if not failures else 1


if __name__ == "__main__":
    code = 1
    try:
        code = main()
    except Exception as e:  # noqa: BLE001  the test's own failure, reported with the logs
        log(f"FAIL {e}")
    finally:
        if code != 0:
            print(compose("logs", "--tail", "40", check=False), file=sys.stderr)
        if os.environ.get("TGPO_KEEP_CLUSTER") != "1":
            compose("down", "-v", check=False)
    sys.exit(code)
