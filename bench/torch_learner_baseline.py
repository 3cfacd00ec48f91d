#!/usr/bin/env python3
"""PyTorch baseline of `learner bench`: the same combined update, on CPU, as one JSON line.

Mirrors learner/src/{sac,icm,agent,nn,adam,bench}.rs. One update = take-off SAC update (its
rewards plus the ICM's curiosity reward) + flight-landing SAC update + ICM update, each phase
on its own batch; 3 fixed random batches cycled as bench.rs does.
Usage: torch_learner_baseline.py [--hidden 512 512 512] [--batch 1024] [--icm-hidden 256 256]
                                 [--icm-scale 1.0] [--critic-layer-norm] [--threads 2]
                                 [--seconds 10] [--warmup 2]
"""
import argparse, json, math, resource, time

import torch
import torch.nn as nn
import torch.nn.functional as F

OBS, ACT = 17, 12                     # bench.rs OBS_DIM, ACT_DIM
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0  # nn.rs
GAMMA, TAU, TARGET_ENTROPY = 0.99, 0.005, -12.0
R_CMAX, W_C = 100.0, 1.0              # icm r_cmax, w_c


def mlp(dims, layer_norm=False):
    """ReLU MLP [in, hidden..., out], nn.Linear's default init (= nn.rs's U(±1/√fan_in));
    `layer_norm`: LayerNorm without scale or shift before each hidden ReLU (nn.rs, ε 1e-5)."""
    layers = []
    for i in range(len(dims) - 1):
        layers.append(nn.Linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2:
            if layer_norm:
                layers.append(nn.LayerNorm(dims[i + 1], eps=1e-5, elementwise_affine=False))
            layers.append(nn.ReLU())
    return nn.Sequential(*layers)


class Sac:
    def __init__(self, hidden, ln=False):
        self.actor = mlp([OBS, *hidden, 2 * ACT])
        q = lambda: mlp([OBS + ACT, *hidden, 1], ln)
        self.q1, self.q2 = q(), q()
        self.q1t, self.q2t = q(), q()
        self.q1t.load_state_dict(self.q1.state_dict())
        self.q2t.load_state_dict(self.q2.state_dict())
        for p in [*self.q1t.parameters(), *self.q2t.parameters()]:
            p.requires_grad_(False)
        self.log_alpha = torch.zeros(1, requires_grad=True)  # init_alpha 1
        self.critic_params = [*self.q1.parameters(), *self.q2.parameters()]
        self.target_params = [*self.q1t.parameters(), *self.q2t.parameters()]
        self.opt_actor = torch.optim.Adam(self.actor.parameters(), lr=5e-4)
        self.opt_critic = torch.optim.Adam(self.critic_params, lr=1e-3)
        self.opt_alpha = torch.optim.Adam([self.log_alpha], lr=5e-4)

    def sample(self, obs):
        """Reparameterized tanh-Gaussian sample and its log-prob [B, 1] (nn.rs)."""
        out = self.actor(obs)
        mean, raw = out[:, :ACT], out[:, ACT:]
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (torch.tanh(raw) + 1)
        eps = torch.randn_like(mean)
        u = mean + log_std.exp() * eps
        gauss = -0.5 * eps.square() - log_std - 0.5 * math.log(2 * math.pi)
        log_jac = 2 * (math.log(2) - u - F.softplus(-2 * u))  # log(1 − tanh² u)
        return torch.tanh(u), (gauss - log_jac).sum(-1, keepdim=True)

    def update(self, o, a, r, o2, nd):
        # Critics: mse(q1, y) + mse(q2, y), y = r + γ (1−d)(min Q̄(o', a') − α log π(a'|o')).
        with torch.no_grad():
            a2, logp2 = self.sample(o2)
            oa2 = torch.cat([o2, a2], -1)
            soft = torch.min(self.q1t(oa2), self.q2t(oa2)) - self.log_alpha.exp() * logp2
            y = r + GAMMA * nd * soft
        oa = torch.cat([o, a], -1)
        critic_loss = F.mse_loss(self.q1(oa), y) + F.mse_loss(self.q2(oa), y)
        self.opt_critic.zero_grad()
        critic_loss.backward()
        self.opt_critic.step()

        # Actor: mean(α log π − min Q(o, ã)); critics frozen so no weight grads are computed
        # (the same work as nn.rs's forward_detached).
        for p in self.critic_params:
            p.requires_grad_(False)
        pi, logp = self.sample(o)
        oa_pi = torch.cat([o, pi], -1)
        actor_loss = (self.log_alpha.detach().exp() * logp - torch.min(self.q1(oa_pi), self.q2(oa_pi))).mean()
        self.opt_actor.zero_grad()
        actor_loss.backward()
        self.opt_actor.step()
        for p in self.critic_params:
            p.requires_grad_(True)

        # Temperature: mean(−log α (log π + H̄)).
        alpha_loss = (-self.log_alpha * (logp.detach() + TARGET_ENTROPY)).mean()
        self.opt_alpha.zero_grad()
        alpha_loss.backward()
        self.opt_alpha.step()

        # Polyak: θ̄ ← τ θ + (1 − τ) θ̄ over both target critics.
        with torch.no_grad():
            torch._foreach_lerp_(self.target_params, self.critic_params, TAU)
        # The metrics learner reads out each update (forces nothing extra on CPU, but keeps parity).
        return critic_loss.item(), actor_loss.item(), alpha_loss.item()


class Icm:
    def __init__(self, hidden):
        self.fwd = mlp([OBS + ACT, *hidden, OBS])
        self.inv = mlp([2 * OBS, *hidden, ACT])
        self.opt = torch.optim.Adam([*self.fwd.parameters(), *self.inv.parameters()], lr=1e-3)

    def losses(self, o, a, o2):
        """Per-sample L_o = ½‖f_o(o,a) − o'‖², L_a = ½‖f_a(o,o') − a‖², each [B, 1]."""
        l_o = 0.5 * (self.fwd(torch.cat([o, a], -1)) - o2).square().sum(-1, keepdim=True)
        l_a = 0.5 * (self.inv(torch.cat([o, o2], -1)) - a).square().sum(-1, keepdim=True)
        return l_o, l_a

    def reward(self, o, a, o2):
        with torch.no_grad():
            l_o, l_a = self.losses(o, a, o2)
            return (l_o + l_a).clamp(0.0, R_CMAX)

    def update(self, o, a, o2):
        l_o, l_a = self.losses(o, a, o2)
        loss = l_o.mean() + l_a.mean()
        self.opt.zero_grad()
        loss.backward()
        self.opt.step()
        return loss.item()


def random_batch(gen, n):
    """bench.rs random_batch: U(−1, 1) data, terminal every 50th row."""
    u = lambda *s: torch.rand(*s, generator=gen) * 2 - 1
    nd = torch.ones(n, 1)
    nd[::50] = 0.0
    return u(n, OBS), u(n, ACT), u(n, 1), u(n, OBS), nd


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--hidden", type=int, nargs="+", default=[512, 512, 512])
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--icm-hidden", type=int, nargs="+", default=[256, 256])
    ap.add_argument("--icm-scale", type=float, default=1.0, help="reward_scale (paper 1.0, default config 0.01)")
    ap.add_argument("--critic-layer-norm", action="store_true", help="LayerNorm critics (the default config)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--warmup", type=int, default=2)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)

    ln = args.critic_layer_norm
    take_off, flight_landing, icm = Sac(args.hidden, ln), Sac(args.hidden, ln), Icm(args.icm_hidden)
    gen = torch.Generator().manual_seed(1)
    batches = [random_batch(gen, args.batch) for _ in range(3)]

    def update(i):
        o, a, r, o2, nd = batches[i % 3]
        r_c = icm.reward(o, a, o2)                 # before the SAC update, current ICM
        take_off.update(o, a, r + W_C * args.icm_scale * r_c, o2, nd)
        flight_landing.update(*batches[(i + 1) % 3])
        icm.update(o, a, o2)                       # on the take-off batch

    for i in range(args.warmup):
        update(i)
    n, start = 0, time.perf_counter()
    while n == 0 or time.perf_counter() - start < args.seconds:
        update(n)
        n += 1
    secs = time.perf_counter() - start
    print(json.dumps({"engine": "pytorch", "version": torch.__version__, "updates_per_s": n / secs,
                      "seconds_per_update": secs / n, "updates": n, "hidden": args.hidden,
                      "batch_size": args.batch, "icm_hidden": args.icm_hidden,
                      "critic_layer_norm": ln,
                      "threads": torch.get_num_threads(),
                      "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024}))


if __name__ == "__main__":
    main()
