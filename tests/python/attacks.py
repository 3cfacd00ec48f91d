"""Attacks on a learner by a holder of the cluster token (issue 44), from a client that is not
tgpo's: Python grpcio stubs generated from the .proto files. tests/tests/adversarial.rs runs it
against a learner with a cluster, an admin and an evaluator token, and checks each outcome.

Usage: python3 tests/python/attacks.py HOST:PORT
Environment: TGPO_TOKEN (the cluster token), TGPO_EVALUATOR_TOKEN (the evaluator token).
Prints one JSON object: for each attack, what the learner answered (a gRPC code name, or "OK")
and the figures the attack tried to move.
"""
import json
import os
import sys

import grpc

import status as tgpo


def code(call):
    """The gRPC code name a call ended with ("OK" when it returned)."""
    try:
        call()
        return "OK"
    except grpc.RpcError as e:
        return e.code().name


class Peer:
    """One attacker's channel with its token, and the actor credential once registered."""

    def __init__(self, addr, token):
        self.pb, grpc_mod = tgpo._stubs()
        from tgpo.v1 import replay_pb2, replay_pb2_grpc

        self.rpb = replay_pb2
        ch = tgpo.channel(addr)
        self.learner = grpc_mod.LearnerStub(ch)
        self.replay = replay_pb2_grpc.ReplayStub(ch)
        self.token = token
        self.credential = None

    def md(self, credential=None):
        m = [("authorization", f"Bearer {self.token}")]
        c = credential if credential is not None else self.credential
        if c:
            m.append(("x-tgpo-actor", c))
        return m

    def status(self):
        return self.learner.Status(self.pb.LearnerStatusRequest(), metadata=self.md())

    def hello(self, evaluator=False):
        layout = self.status().replay.layout
        r = self.learner.Hello(
            self.pb.HelloRequest(layout=layout, hostname="attacker", evaluator=evaluator), metadata=self.md()
        )
        self.credential = r.actor_credential
        return r

    def report(self, actor_id, episodes=(), env_steps=0, credential=None):
        req = self.pb.ReportRequest(actor_id=actor_id, episodes=list(episodes), env_steps=env_steps)
        return self.learner.Report(req, metadata=self.md(credential))


def fake_episodes(peer, reports=40, per_report=4096):
    """Reports of thousands of episodes no transition backs: the run must not end."""
    h = peer.hello()
    ep = peer.pb.EpisodeReport(steps=120, take_off_steps=60, flight_landing_steps=60, z_i=0.5, x_i=0.3)
    codes = [code(lambda: peer.report(h.actor_id, [ep] * per_report)) for _ in range(reports)]
    s = peer.status()
    return {"codes": sorted(set(codes)), "episodes": s.episodes, "pending": s.episodes_pending,
            "unbacked": s.episodes_unbacked}


def bad_values(peer):
    """Reports whose figures no episode can have: each refused, naming the field."""
    h = peer.hello()
    ep = lambda **kw: peer.pb.EpisodeReport(steps=120, take_off_steps=60, flight_landing_steps=60, **kw)
    return {
        "z_i_inf": code(lambda: peer.report(h.actor_id, [ep(z_i=float("inf"))])),
        "x_i_nan": code(lambda: peer.report(h.actor_id, [ep(x_i=float("nan"))])),
        "return_minus_inf": code(lambda: peer.report(h.actor_id, [ep(return_take_off=float("-inf"))])),
        "env_steps_max": code(lambda: peer.report(h.actor_id, env_steps=2**64 - 1)),
        "mean_z_i": peer.status().jumps.mean_z_i,
    }


def impersonation(peer):
    """Speaking as another actor: its id under our credential, no credential, a forged one."""
    victim = peer.hello().actor_id
    mine = peer.hello()
    forged = mine.actor_credential.replace(f".{mine.actor_id}.", f".{victim}.")
    return {
        "other_id": code(lambda: peer.report(victim)),
        "no_credential": code(lambda: peer.learner.Report(
            peer.pb.ReportRequest(actor_id=victim), metadata=[("authorization", f"Bearer {peer.token}")])),
        "forged": code(lambda: peer.report(victim, credential=forged)),
        "own_id": code(lambda: peer.report(mine.actor_id)),
        "watch_other": code(lambda: next(iter(peer.learner.WatchPolicy(
            peer.pb.WatchPolicyRequest(actor_id=victim), metadata=peer.md())))),
    }


def insert_as_other(peer):
    """Transitions carrying another actor's id under our credential."""
    victim = peer.hello().actor_id
    mine = peer.hello()
    layout = peer.status().replay.layout
    t = peer.rpb.Transition(
        obs=[0.0] * layout.obs_dim, action=[0.0] * layout.act_dim, next_obs=[0.0] * layout.obs_dim,
        phase=1, actor_id=victim, reward=0.0, terms=peer.rpb.RewardTerms(),
    )
    req = peer.rpb.InsertRequest(layout=layout, transitions=[t])
    other = code(lambda: peer.replay.InsertBatch(req, metadata=peer.md()))
    t.actor_id = mine.actor_id
    own = code(lambda: peer.replay.InsertBatch(peer.rpb.InsertRequest(layout=layout, transitions=[t]),
                                               metadata=peer.md()))
    return {"other_id": other, "own_id": own}


def many_ids(peer, hellos=100):
    """A new actor id every few reports: registrations from one address are bounded."""
    codes = [code(lambda: peer.hello()) for _ in range(hellos)]
    return {"ok": codes.count("OK"), "refused": codes.count("RESOURCE_EXHAUSTED")}


def forged_scores(peer, evaluator_token):
    """A validation with an impossible score, and from peers that are no evaluators."""
    s = peer.status()
    version = s.policy_version
    as_cluster = code(lambda: peer.hello(evaluator=True))
    trainer = peer.hello()
    v = peer.pb.ValidationReport(actor_id=trainer.actor_id, policy_version=version, jumps=10,
                                 score=1e300, success_rate=1.0, mean_height_m=0.4,
                                 policy_blob=trainer.policy_blob)
    by_trainer = code(lambda: peer.learner.ReportValidation(v, metadata=peer.md()))
    ev = Peer.__new__(Peer)
    ev.__dict__.update(peer.__dict__)
    ev.token, ev.credential = evaluator_token, None
    e = ev.hello(evaluator=True)
    v.actor_id = e.actor_id
    out_of_range = code(lambda: ev.learner.ReportValidation(v, metadata=ev.md()))
    return {"hello_as_evaluator_with_cluster_token": as_cluster, "by_trainer": by_trainer,
            "score_1e300": out_of_range, "validations_refused": peer.status().validations_refused}


def main():
    addr = sys.argv[1]
    peer = Peer(addr, os.environ["TGPO_TOKEN"])
    out = {
        "fake_episodes": fake_episodes(peer),
        "bad_values": bad_values(peer),
        "impersonation": impersonation(peer),
        "insert_as_other": insert_as_other(peer),
        "forged_scores": forged_scores(peer, os.environ["TGPO_EVALUATOR_TOKEN"]),
        # Last: it spends this address's registration budget.
        "many_ids": many_ids(peer),
    }
    s = peer.status()
    out["auth"] = {"bad_credential": s.auth.bad_credential, "not_this_actor": s.auth.not_this_actor}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
