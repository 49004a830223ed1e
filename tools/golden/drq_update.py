#!/usr/bin/python3
"""One DrQ (SAC + augmentation) update in PyTorch, written the way the authors' DrQ
(moojink/drq ego_drq.py, after Kostrikov et al.'s drq.py) structures it, independent of the
C++ learner: the golden reference for tests/learn/test_drq_golden.cpp.

It makes one case from a seed: parameters (PyTorch's default init, LayerNorm gains and the
target critic perturbed so that every tensor matters), a batch of two augmented copies of obs
and of next obs per camera, proprioception, actions, rewards, per-sample discounts (one of them
0, a terminal next obs) and the standard normals of both policy samples; writes them to
CASE/input (manifest.json + .npy, the C++ names of tools/interchange.hpp drq_tensors), performs

  critic step: y = mean over the two next-obs copies of r + d (min Q'(next, a') - alpha log pi(a')),
    a' ~ pi(next) from the actor (its own trunk on the shared convs), Q' the target critic with
    its own encoder; loss = sum over the two obs copies of MSE(Q1, y) + MSE(Q2, y); Adam on the
    critic (convs, critic trunk, Q heads);
  actor step (on the first obs copy, conv features detached in actor and critic):
    mean(alpha.detach() log pi(a) - min Q(obs, a)); Adam on the actor (its trunk, its MLP and the
    tied convs, which get no gradient);
  temperature step: mean(alpha (-log pi - target_entropy).detach()); Adam on log_alpha;
  soft update of the whole target critic (encoder, trunk, heads) with tau,

and writes CASE/expected: every parameter after the update, grad.<name>.npy for the gradients
each optimiser stepped with (the critic's before its step, the actor's and log_alpha's before
theirs), and losses.npy = [critic_loss, actor_loss, alpha_loss, q_mean, target_mean, entropy,
alpha_after]. The encoder maps pixels to x / 255 - 0.5 as this project's shared encoder does
(the authors' DrQ divides by 255 only: a constant shift of the input that conv1's bias absorbs).

Regenerate the committed cases (repository root; Debian's python3-torch, run /usr/bin/python3):

  /usr/bin/python3 tools/golden/drq_update.py tests/data/golden/drq-h+p h+p 29
  /usr/bin/python3 tools/golden/drq_update.py tests/data/golden/drq-h+3+p h+3+p 8
"""
import copy
import json
import math
import os
import sys

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from torch.distributions import Normal
from torch.distributions.transforms import TanhTransform

CFG = dict(height=16, width=16, frame_stack=3, proprio_dim=3, action_dim=4, feature_dim=6,
           hidden=16, filters=8, encoder_layers=4, batch=5, lr=1e-3, tau=0.01,
           init_temperature=0.1, log_std_min=-10.0, log_std_max=2.0)


class Encoder(nn.Module):
    """convs (stride 2, then 1) with ReLU -> flatten (f, y, x) -> Linear -> LayerNorm -> tanh."""

    def __init__(self, c):
        super().__init__()
        mods, h, w, ch = [], c["height"], c["width"], 3 * c["frame_stack"]
        for i in range(c["encoder_layers"]):
            s = 2 if i == 0 else 1
            mods += [nn.Conv2d(ch, c["filters"], 3, stride=s), nn.ReLU()]
            h, w, ch = (h - 3) // s + 1, (w - 3) // s + 1, c["filters"]
        self.convs = nn.Sequential(*mods)
        self.trunk = nn.Sequential(nn.Linear(ch * h * w, c["feature_dim"]), nn.LayerNorm(c["feature_dim"]))

    def forward_conv(self, obs):
        h = self.convs(obs.float() / 255.0 - 0.5)
        return h.reshape(h.shape[0], -1)

    def forward(self, obs, detach=False):
        h = self.forward_conv(obs)
        if detach:
            h = h.detach()
        return torch.tanh(self.trunk(h))


def mlp(i, h, o):
    return nn.Sequential(nn.Linear(i, h), nn.ReLU(), nn.Linear(h, h), nn.ReLU(), nn.Linear(h, o))


class Actor(nn.Module):
    def __init__(self, c, cams):
        super().__init__()
        self.encoders = nn.ModuleDict({k: Encoder(c) for k in cams})
        r = len(cams) * c["feature_dim"] + c["frame_stack"] * c["proprio_dim"]
        self.policy = mlp(r, c["hidden"], 2 * c["action_dim"])
        self.lo, self.hi = c["log_std_min"], c["log_std_max"]

    def forward(self, obs, p, eps, detach_encoder=False):
        """A reparameterised sample of the tanh-squashed Gaussian and its log-probability."""
        z = torch.cat([self.encoders[k](obs[k], detach=detach_encoder) for k in self.encoders] + [p], dim=1)
        mu, log_std = self.policy(z).chunk(2, dim=-1)
        log_std = torch.tanh(log_std)
        log_std = self.lo + 0.5 * (self.hi - self.lo) * (log_std + 1)
        std = log_std.exp()
        base = Normal(mu, std)
        u = mu + std * eps  # base.rsample() with the given noise
        t = TanhTransform()
        a = t(u)
        # TransformedDistribution.log_prob with the cached pre-image u.
        log_prob = base.log_prob(u) - t.log_abs_det_jacobian(u, a)
        return a, log_prob.sum(-1, keepdim=True)


class Critic(nn.Module):
    def __init__(self, c, cams):
        super().__init__()
        self.encoders = nn.ModuleDict({k: Encoder(c) for k in cams})
        r = len(cams) * c["feature_dim"] + c["frame_stack"] * c["proprio_dim"] + c["action_dim"]
        self.Q1 = mlp(r, c["hidden"], 1)
        self.Q2 = mlp(r, c["hidden"], 1)

    def forward(self, obs, p, a, detach_encoder=False):
        z = torch.cat([self.encoders[k](obs[k], detach=detach_encoder) for k in self.encoders] + [p, a], dim=1)
        return self.Q1(z), self.Q2(z)


def names(actor, critic, target, log_alpha, cams):
    """C++ tensor name -> PyTorch tensor."""
    out = {}
    for prefix, enc_of in (("encoder_%s", critic), ("encoder_%s_target", target)):
        for k in cams:
            e = enc_of.encoders[k]
            for n, t in e.convs.named_parameters():
                out[(prefix % k) + ".convs." + n] = t
            for n, t in e.trunk.named_parameters():
                out[(prefix % k) + ".trunk." + n] = t
    for k in cams:
        for n, t in actor.encoders[k].trunk.named_parameters():
            out["actor.trunk_%s.%s" % (k, n)] = t
    for n, t in actor.policy.named_parameters():
        out["actor.policy." + n] = t
    for tag, m in (("critic", critic), ("critic_target", target)):
        for q in ("Q1", "Q2"):
            for n, t in getattr(m, q).named_parameters():
                out["%s.%s.%s" % (tag, q, n)] = t
    out["log_alpha"] = log_alpha
    return out


def main(case, preset, seed):
    cams = {"h+p": ["h"], "3+p": ["3"], "h+3+p": ["h", "3"]}[preset]
    c = dict(CFG, cameras=cams, preset=preset)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    B, A, Fs, P = c["batch"], c["action_dim"], c["frame_stack"], c["proprio_dim"]
    actor, critic = Actor(c, cams), Critic(c, cams)
    target = copy.deepcopy(critic)
    log_alpha = torch.tensor(math.log(c["init_temperature"]), dtype=torch.float32, requires_grad=True)
    with torch.no_grad():
        # Non-trivial LayerNorm gains and biases, and a target that differs from the critic.
        for m in (actor, critic):
            for mod in m.modules():
                if isinstance(mod, nn.LayerNorm):
                    mod.weight.add_(0.2 * torch.randn_like(mod.weight))
                    mod.bias.add_(0.2 * torch.randn_like(mod.bias))
        for p_t, p in zip(target.parameters(), critic.parameters()):
            p_t.copy_(p + 0.05 * torch.randn_like(p))
    # Tie the actor's convs to the critic's (after the target copy, as DRQAgent.__init__).
    for k in cams:
        actor.encoders[k].convs = critic.encoders[k].convs

    table = names(actor, critic, target, log_alpha, cams)
    inp, exp = os.path.join(case, "input"), os.path.join(case, "expected")
    os.makedirs(inp, exist_ok=True)
    os.makedirs(exp, exist_ok=True)
    tensors = []
    for n, t in table.items():
        np.save(os.path.join(inp, n + ".npy"), t.detach().numpy().astype(np.float32))
        tensors.append({"name": n, "shape": list(t.shape)})

    H, W = c["height"], c["width"]
    batch = {}
    for k in cams:
        batch["obs_" + k] = rng.integers(0, 256, (2 * B, 3 * Fs, H, W), dtype=np.uint8)
        batch["next_obs_" + k] = rng.integers(0, 256, (2 * B, 3 * Fs, H, W), dtype=np.uint8)
    batch["p_obs"] = rng.uniform(-1, 1, (B, Fs * P)).astype(np.float32)
    batch["p_next"] = rng.uniform(-1, 1, (B, Fs * P)).astype(np.float32)
    batch["action"] = rng.uniform(-0.99, 0.99, (B, A)).astype(np.float32)
    batch["reward"] = rng.uniform(-1, 2, (B,)).astype(np.float32)
    batch["discount"] = np.full((B,), 0.99 ** 3, dtype=np.float32)
    batch["discount"][1] = 0.0  # a next obs that ends its episode (timeout_terminal)
    batch["eps_target"] = rng.standard_normal((2 * B, A)).astype(np.float32)
    batch["eps_actor"] = rng.standard_normal((B, A)).astype(np.float32)
    for n, v in batch.items():
        np.save(os.path.join(inp, "batch." + n + ".npy"), v)
    json.dump({"config": c, "tensors": tensors}, open(os.path.join(inp, "manifest.json"), "w"), indent=1)

    t = {n: torch.from_numpy(v) for n, v in batch.items()}
    obs = [{k: t["obs_" + k][i * B:(i + 1) * B] for k in cams} for i in range(2)]
    nxt = [{k: t["next_obs_" + k][i * B:(i + 1) * B] for k in cams} for i in range(2)]
    reward, discount = t["reward"].unsqueeze(1), t["discount"].unsqueeze(1)
    eps_t, eps_a = t["eps_target"], t["eps_actor"]

    kink = [float("inf")]

    def relu_input(module, inputs):
        kink[0] = min(kink[0], inputs[0].detach().abs().min().item())

    for m in (actor, critic, target):
        for mod in m.modules():
            if isinstance(mod, nn.ReLU):
                mod.register_forward_pre_hook(relu_input)

    lr = c["lr"]
    actor_opt = torch.optim.Adam(actor.parameters(), lr=lr)
    critic_opt = torch.optim.Adam(critic.parameters(), lr=lr)
    alpha_opt = torch.optim.Adam([log_alpha], lr=lr)
    target_entropy = -A

    # ---- critic ------------------------------------------------------------------------------
    alpha = log_alpha.exp()
    with torch.no_grad():
        ys = []
        for i in range(2):
            a_next, lp = actor(nxt[i], t["p_next"], eps_t[i * B:(i + 1) * B])
            tq1, tq2 = target(nxt[i], t["p_next"], a_next)
            v = torch.min(tq1, tq2) - alpha.detach() * lp
            ys.append(reward + discount * v)
        y = (ys[0] + ys[1]) / 2
    q1, q2 = critic(obs[0], t["p_obs"], t["action"])
    critic_loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
    q1a, q2a = critic(obs[1], t["p_obs"], t["action"])
    critic_loss = critic_loss + F.mse_loss(q1a, y) + F.mse_loss(q2a, y)
    critic_opt.zero_grad()
    critic_loss.backward()
    grads = {}
    for n, p in table.items():
        if (n.startswith("encoder_") and not n.endswith("_target") and "_target." not in n) or n.startswith("critic."):
            grads[n] = p.grad.detach().clone()
    critic_opt.step()

    # ---- actor and temperature ---------------------------------------------------------------
    a, lp = actor(obs[0], t["p_obs"], eps_a, detach_encoder=True)
    aq1, aq2 = critic(obs[0], t["p_obs"], a, detach_encoder=True)
    actor_loss = (alpha.detach() * lp - torch.min(aq1, aq2)).mean()
    actor_opt.zero_grad()
    actor_loss.backward()
    for n, p in table.items():
        if n.startswith("actor."):
            grads[n] = p.grad.detach().clone()
    actor_opt.step()
    alpha_opt.zero_grad()
    alpha_loss = (alpha * (-lp - target_entropy).detach()).mean()
    alpha_loss.backward()
    grads["log_alpha"] = log_alpha.grad.detach().clone()
    alpha_opt.step()

    # ---- soft target update ------------------------------------------------------------------
    with torch.no_grad():
        for p, tp in zip(critic.parameters(), target.parameters()):
            tp.copy_(c["tau"] * p + (1 - c["tau"]) * tp)

    for n, p in table.items():
        np.save(os.path.join(exp, n + ".npy"), p.detach().numpy().astype(np.float32))
    for n, g in grads.items():
        np.save(os.path.join(exp, "grad." + n + ".npy"), g.numpy().astype(np.float32))
    losses = [critic_loss.item(), actor_loss.item(), alpha_loss.item(), 0.5 * (q1 + q2).mean().item(),
              y.mean().item(), -lp.mean().item(), log_alpha.exp().item()]
    np.save(os.path.join(exp, "losses.npy"), np.array(losses, dtype=np.float32))
    if kink[0] < 1e-5:
        print("warning: a ReLU input is within %.3g of its kink (choose another seed)" % kink[0], file=sys.stderr)
    print(case, "closest ReLU input to 0: %.3g" % kink[0],
          dict(zip(["critic_loss", "actor_loss", "alpha_loss", "q_mean", "target_mean", "entropy", "alpha"], losses)))


if __name__ == "__main__":
    if len(sys.argv) != 4:
        sys.exit("usage: /usr/bin/python3 tools/golden/drq_update.py CASE_DIR h+p|3+p|h+3+p SEED")
    torch.set_num_threads(1)
    main(sys.argv[1], sys.argv[2], int(sys.argv[3]))
