#!/usr/bin/python3
"""The peer: one DrQ-v2 update in PyTorch on the CPU, timed, to set `hands`' learner against
(issue 28; README/docs "performance"). Run by hand, not in CI; `tools/peer/compare.sh` runs it
and the matching `bench_update` rows on the same machine in one go and prints the ratio.

The update is the one `learn/agents/drqv2.cpp` performs and tools/golden/drqv2_update.py checks
(same modules): random-shift augmentation (replicate pad 4, integer shifts, per sample, camera,
obs and next obs) of uint8 frame stacks, one encoder per camera (conv 3x3/2 + 3 conv 3x3/1, 32
filters, trunk Linear -> LayerNorm -> Tanh; a VIB camera's trunk gives [mu | log sigma]),
critic + encoders step on the n-step target of the target critic (+ beta KL), actor step on the
detached features, soft target update; one Adam per encoder, actor and critic. Data is random
(the cost does not depend on it). It is configured for speed, fairly: float32, channels-first
(PyTorch's fast CPU conv layout; mkldnn is used where the build has it), no autograd anomaly
mode, parameters' grads set to None, `torch.set_num_threads(threads)`, and tcmalloc preloaded by
compare.sh (glibc malloc page-faults the activations of every update).

  /usr/bin/python3 tools/peer/drqv2_torch.py --scale paper --preset h+3+p+vib3 --threads 2
  /usr/bin/python3 tools/peer/drqv2_torch.py --scale study --preset h+p --threads 1

Prints one line: preset, scale, threads, the median updates/s over --reps timed blocks.
"""
import argparse
import statistics
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

SCALES = {
    # The paper's sizes (bench_update BM_Update): 84 x 84, batch 256, hidden 1024.
    "paper": dict(size=84, batch=256, hidden=1024),
    # The studies' (sweeps/reach-hard-small.toml, bench_update BM_UpdateStudy).
    "study": dict(size=32, batch=64, hidden=256),
}
PRESETS = {  # cameras, and which of them has a VIB
    "h+p": (["h"], [False]),
    "h+3+p": (["h", "3"], [False, False]),
    "h+3+p+vib3": (["h", "3"], [False, True]),
}


class Encoder(nn.Module):
    def __init__(self, channels, size, out, filters=32, layers=4):
        super().__init__()
        mods, s, c = [], size, channels
        for i in range(layers):
            st = 2 if i == 0 else 1
            mods += [nn.Conv2d(c, filters, 3, stride=st), nn.ReLU()]
            s, c = (s - 3) // st + 1, filters
        self.convs = nn.Sequential(*mods)
        self.trunk = nn.Sequential(nn.Linear(c * s * s, out), nn.LayerNorm(out), nn.Tanh())

    def forward(self, x):
        h = self.convs(x.float() / 255.0 - 0.5)
        return self.trunk(h.flatten(1))


def mlp(i, h, o):
    return nn.Sequential(nn.Linear(i, h), nn.ReLU(), nn.Linear(h, h), nn.ReLU(), nn.Linear(h, o))


def random_shift(x, pad=4):
    """DrQ-v2's augmentation with integer shifts: replicate pad, then a per-sample crop."""
    n, c, h, w = x.shape
    padded = F.pad(x.float(), (pad, pad, pad, pad), mode="replicate")
    sx = torch.randint(0, 2 * pad + 1, (n,))
    sy = torch.randint(0, 2 * pad + 1, (n,))
    rows = (sy[:, None] + torch.arange(h)[None, :])  # (n, h)
    cols = (sx[:, None] + torch.arange(w)[None, :])  # (n, w)
    idx_n = torch.arange(n)[:, None, None]
    return padded.permute(0, 2, 3, 1)[idx_n, rows[:, :, None], cols[:, None, :]].permute(0, 3, 1, 2)


class Update:
    def __init__(self, preset, size, batch, hidden, feature=50, stack=3, proprio=4, action=4, beta=10.0):
        cams, vib = PRESETS[preset]
        self.cams, self.vib, self.feature, self.beta = cams, vib, feature, beta
        self.encs = [Encoder(3 * stack, size, 2 * feature if v else feature) for v in vib]
        rdim = len(cams) * feature + stack * proprio
        self.actor = mlp(rdim, hidden, action)
        self.critic = nn.ModuleList([mlp(rdim + action, hidden, 1), mlp(rdim + action, hidden, 1)])
        self.target = nn.ModuleList([mlp(rdim + action, hidden, 1), mlp(rdim + action, hidden, 1)])
        self.target.load_state_dict(self.critic.state_dict())
        self.enc_opt = [torch.optim.Adam(e.parameters(), lr=1e-4) for e in self.encs]
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=1e-4)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=1e-4)
        g = torch.Generator().manual_seed(0)
        b, s = batch, size
        self.obs = [torch.randint(0, 256, (b, 3 * stack, s, s), dtype=torch.uint8, generator=g) for _ in cams]
        self.nxt = [torch.randint(0, 256, (b, 3 * stack, s, s), dtype=torch.uint8, generator=g) for _ in cams]
        self.p = torch.rand(b, stack * proprio, generator=g)
        self.pn = torch.rand(b, stack * proprio, generator=g)
        self.a = torch.rand(b, action, generator=g) * 2 - 1
        self.r = torch.rand(b, generator=g)
        self.std, self.clip = 0.2, 0.3

    def encode(self, i, x):
        t = self.encs[i](x)
        if not self.vib[i]:
            return t, None
        mu, log_std = t[:, : self.feature], t[:, self.feature:]
        s = torch.exp(log_std)
        z = mu + s * torch.randn_like(mu)
        return z, (0.5 * (mu * mu + s * s - 1.0) - log_std).sum(1).mean()

    def sample(self, mu):
        eps = torch.clamp(torch.randn_like(mu) * self.std, -self.clip, self.clip)
        x = mu + eps
        return x - x.detach() + torch.clamp(x, -1 + 1e-6, 1 - 1e-6).detach()

    def q(self, nets, r, a):
        x = torch.cat([r, a], 1)
        return nets[0](x).squeeze(1), nets[1](x).squeeze(1)

    def step(self):
        obs = [random_shift(o) for o in self.obs]
        nxt = [random_shift(o) for o in self.nxt]
        with torch.no_grad():
            rn = torch.cat([self.encode(i, nxt[i])[0] for i in range(len(self.cams))] + [self.pn], 1)
            an = self.sample(torch.tanh(self.actor(rn)))
            t1, t2 = self.q(self.target, rn, an)
            y = self.r + 0.99 ** 3 * torch.min(t1, t2)
        zs, loss = [], 0.0
        for i in range(len(self.cams)):
            z, kl = self.encode(i, obs[i])
            zs.append(z)
            if kl is not None:
                loss = loss + self.beta * kl
        rep = torch.cat(zs + [self.p], 1)
        q1, q2 = self.q(self.critic, rep, self.a)
        loss = loss + F.mse_loss(q1, y) + F.mse_loss(q2, y)
        for o in self.enc_opt + [self.critic_opt]:
            o.zero_grad(set_to_none=True)
        loss.backward()
        self.critic_opt.step()
        for o in self.enc_opt:
            o.step()
        r = rep.detach()
        a1, a2 = self.q(self.critic, r, self.sample(torch.tanh(self.actor(r))))
        actor_loss = -torch.min(a1, a2).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        actor_loss.backward()
        self.actor_opt.step()
        with torch.no_grad():
            for p, tp in zip(self.critic.parameters(), self.target.parameters()):
                tp.lerp_(p, 0.01)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--preset", default="h+3+p+vib3", choices=sorted(PRESETS))
    ap.add_argument("--scale", default="paper", choices=sorted(SCALES))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=5, help="timed blocks; the median is printed")
    ap.add_argument("--seconds", type=float, default=4.0, help="length of one timed block")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    u = Update(args.preset, **SCALES[args.scale])
    for _ in range(3):  # warm-up: allocator, mkldnn primitives
        u.step()
    rates = []
    for _ in range(args.reps):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < args.seconds:
            u.step()
            n += 1
        rates.append(n / (time.perf_counter() - t0))
    print("torch %s preset=%s scale=%s threads=%d updates_per_s=%.3f (median of %d; %s)" % (
        torch.__version__, args.preset, args.scale, args.threads, statistics.median(rates), args.reps,
        " ".join("%.3f" % r for r in rates)))


if __name__ == "__main__":
    main()
