#!/usr/bin/python3
"""One DrQ-v2 update in PyTorch, independent of the C++ learner: the golden reference for
tests/learn/test_golden.cpp.

It reads a directory written by `hands export` (parameters in PyTorch's layout + manifest.json,
one augmented batch + batch.json, and the exact standard normals the C++ update draws), performs
  critic + encoder step (MSE of both heads against the n-step target of the target critic, plus
  beta * KL of each VIB camera and, for l2, (alpha / B) * MSE(normalize(z_from),
  stopgrad normalize(z_to)) with rows normalised to unit length, as the authors' meta_drqv2.py;
  their equal term on next_obs has no gradient and is left out) -> actor step
  (-min(Q1, Q2) of a straight-through clamped policy sample on the detached features) -> soft
  target update (tau),
with one Adam per encoder and one each for actor and critic (lr from the manifest, betas 0.9 /
0.999, eps 1e-8), and writes into OUT: every parameter after the update (same names as the
input), `grad.<name>.npy` for the gradients left in the encoders, actor and critic, and
`losses.npy` = [critic_loss, actor_loss, q_mean, target_mean, kl, kl_weighted, l2]. It warns
when some ReLU input lies within 1e-5 of zero: there float32 rounding may send the two
implementations down different branches, so pick cases that stay clear of kinks.

Regenerate the committed cases (from the repository root, with Debian's python3-torch:
`apt-get install -y python3-torch`; run /usr/bin/python3, not another interpreter):

  cmake --build build/release --target hands
  for c in "h+3+p" "h+3+p+vib3" "h+3+p+vibh+vib3" "h+3+p+l2" "p"; do
    d=tests/data/golden/$c
    ./build/release/hands export out=$d/input agent=$c size=24 feature_dim=6 hidden=16 \
        filters=8 batch=5 seed=6 step=200000 update_index=7 l2_alpha=100 \
        actor_gain=6
    /usr/bin/python3 tools/golden/drqv2_update.py $d/input $d/expected
  done
"""
import json
import os
import sys

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F


def load(d, name, dtype=np.float32):
    a = np.load(os.path.join(d, name + ".npy"))
    assert a.dtype == dtype, (name, a.dtype)
    return torch.from_numpy(a.copy())


class Encoder(nn.Module):
    """obs / 255 - 0.5 -> conv (stride 2) -> ReLU -> (conv -> ReLU) ... -> flatten (f, y, x)
    -> Linear -> LayerNorm -> Tanh."""

    def __init__(self, channels, filters, layers, height, width, out):
        super().__init__()
        mods, h, w, c = [], height, width, channels
        for i in range(layers):
            s = 2 if i == 0 else 1
            mods += [nn.Conv2d(c, filters, 3, stride=s), nn.ReLU()]
            h, w, c = (h - 3) // s + 1, (w - 3) // s + 1, filters
        self.convs = nn.Sequential(*mods)
        self.trunk = nn.Sequential(nn.Linear(c * h * w, out), nn.LayerNorm(out, eps=1e-5), nn.Tanh())

    def forward(self, obs):
        x = obs.float() / 255.0 - 0.5
        h = self.convs(x)
        return self.trunk(h.reshape(h.shape[0], -1))


def mlp(i, h, o):
    return nn.Sequential(nn.Linear(i, h), nn.ReLU(), nn.Linear(h, h), nn.ReLU(), nn.Linear(h, o))


class Actor(nn.Module):
    def __init__(self, r, h, a):
        super().__init__()
        self.policy = mlp(r, h, a)

    def forward(self, repr_):
        return torch.tanh(self.policy(repr_))


class Critic(nn.Module):
    def __init__(self, r, h):
        super().__init__()
        self.Q1 = mlp(r, h, 1)
        self.Q2 = mlp(r, h, 1)

    def forward(self, repr_, a):
        x = torch.cat([repr_, a], dim=1)
        return self.Q1(x).squeeze(1), self.Q2(x).squeeze(1)


def policy_sample(mu, std, clip, normal):
    """DrQ-v2's TruncatedNormal.sample(clip): noise clipped to +-clip, the sample clamped to
    (-1, 1) with a straight-through gradient."""
    eps = torch.clamp(normal * std, -clip, clip)
    x = mu + eps
    clamped = torch.clamp(x, -1.0 + 1e-6, 1.0 - 1e-6)
    policy_sample.clamped += int((clamped != x).sum())
    return x - x.detach() + clamped.detach()


policy_sample.clamped = 0  # how many actions the clamp moved, reported


def main(inp, out):
    man = json.load(open(os.path.join(inp, "manifest.json")))
    cfg = man["config"]
    bj = json.load(open(os.path.join(inp, "batch.json")))
    torch.manual_seed(0)  # nothing is random here; the modules' own init is overwritten

    fdim, stack = cfg["feature_dim"], cfg["frame_stack"]
    cams = ["3p" if c == "3'" else c for c in cfg["cameras"]]
    betas = cfg["vib_beta"]
    p_cols = stack * cfg["proprio_dim"] if cfg["proprio"] else 0
    rdim = len(cams) * fdim + p_cols
    adim, hid = cfg["action_dim"], cfg["hidden"]

    root = nn.Module()
    encs = []
    for c, beta in zip(cams, betas):
        e = Encoder(3 * stack, cfg["filters"], cfg["encoder_layers"], cfg["height"], cfg["width"],
                    2 * fdim if beta >= 0 else fdim)
        root.add_module("encoder_" + c, e)
        encs.append(e)
    root.actor = Actor(rdim, hid, adim)
    root.critic = Critic(rdim + adim, hid)
    root.critic_target = Critic(rdim + adim, hid)
    params = dict(root.named_parameters())
    names = [t["name"] for t in man["tensors"]]
    assert sorted(names) == sorted(params), (sorted(set(names) ^ set(params)))
    with torch.no_grad():
        for n in names:
            v = load(inp, n)
            assert tuple(v.shape) == tuple(params[n].shape), n
            params[n].copy_(v)

    # How close any ReLU input of the update comes to the kink: fp32 rounding differs between
    # implementations by ~1e-7 of the values summed, so an input within that of zero may take the
    # other branch in C++ and move a gradient visibly (a real case at 84 x 84, batch 16: one
    # conv input at 6e-9 moved a filter's gradient by 0.3 %). Cases should stay well clear.
    kink = [float("inf")]

    def relu_input(module, inputs):
        kink[0] = min(kink[0], inputs[0].detach().abs().min().item())

    for m in root.modules():
        if isinstance(m, nn.ReLU):
            m.register_forward_pre_hook(relu_input)

    lr = cfg["lr"]
    enc_opts = [torch.optim.Adam(e.parameters(), lr=lr, betas=(0.9, 0.999), eps=1e-8) for e in encs]
    actor_opt = torch.optim.Adam(root.actor.parameters(), lr=lr, betas=(0.9, 0.999), eps=1e-8)
    critic_opt = torch.optim.Adam(root.critic.parameters(), lr=lr, betas=(0.9, 0.999), eps=1e-8)

    obs = [load(inp, "batch.obs_" + c, np.uint8) for c in cams]
    nxt = [load(inp, "batch.next_obs_" + c, np.uint8) for c in cams]
    p_obs, p_next = load(inp, "batch.p_obs"), load(inp, "batch.p_next")
    action, reward, discount = load(inp, "batch.action"), load(inp, "batch.reward"), load(inp, "batch.discount")
    n_target, n_actor = load(inp, "noise.target"), load(inp, "noise.actor")
    std, clip = float(np.float32(bj["stddev"])), cfg["std_clip"]

    def encode(i, o, noise_name):
        """z (B, F) of camera i, and its KL (mean over the batch of the sum over dims) for VIB."""
        t = encs[i](o)
        if betas[i] < 0:
            return t, None
        mu, log_std = t[:, :fdim], t[:, fdim:]
        s = torch.exp(log_std)
        z = mu + s * load(inp, noise_name + cams[i])
        kl = (0.5 * (mu * mu + s * s - 1.0) - log_std).sum(dim=1).mean()
        return z, kl

    def represent(zs, p):
        return torch.cat(zs + ([p] if p_cols else []), dim=1)

    # ---- critic + encoders -------------------------------------------------------------------
    with torch.no_grad():
        repr_next = represent([encode(i, nxt[i], "noise.vib_next_")[0] for i in range(len(cams))], p_next)
        a_next = policy_sample(root.actor(repr_next), std, clip, n_target)
        tq1, tq2 = root.critic_target(repr_next, a_next)
        y = reward + discount * torch.min(tq1, tq2)
    zs, kls = [], []
    for i in range(len(cams)):
        z, kl = encode(i, obs[i], "noise.vib_obs_")
        zs.append(z)
        kls.append(kl)
    repr_ = represent(zs, p_obs)
    q1, q2 = root.critic(repr_, action)
    critic_loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
    total = critic_loss
    kl_sum, kl_weighted = 0.0, 0.0
    for i, kl in enumerate(kls):
        if kl is not None:
            total = total + betas[i] * kl
            kl_sum += kl.item()
            kl_weighted += betas[i] * kl.item()
    l2 = 0.0
    if cfg["l2_from"] >= 0:
        # Unit-length rows (F.normalize: z / max(|z|, 1e-12)), the target camera's detached, and
        # the MSE weighted by alpha / batch size.
        z_from = F.normalize(zs[cfg["l2_from"]], dim=1, eps=1e-12)
        z_to = F.normalize(zs[cfg["l2_to"]], dim=1, eps=1e-12).detach()
        l2_t = F.mse_loss(z_from, z_to)
        total = total + cfg["l2_alpha"] / z_from.shape[0] * l2_t
        l2 = l2_t.item()
    for o in enc_opts + [critic_opt]:
        o.zero_grad(set_to_none=False)
    total.backward()
    critic_opt.step()
    for o in enc_opts:
        o.step()

    # ---- actor (on the detached features of the critic step; the critic is the updated one) --
    r = repr_.detach()
    a = policy_sample(root.actor(r), std, clip, n_actor)
    aq1, aq2 = root.critic(r, a)
    actor_loss = -torch.min(aq1, aq2).mean()
    actor_opt.zero_grad(set_to_none=False)
    # The critic's gradients accumulate here too, as in DrQ-v2 (they are zeroed before the next
    # critic step); the C++ agent leaves the same sum in its critic store.
    actor_loss.backward()
    actor_opt.step()

    # ---- soft target update ------------------------------------------------------------------
    tau = cfg["tau"]
    with torch.no_grad():
        for p, tp in zip(root.critic.parameters(), root.critic_target.parameters()):
            tp.copy_(tau * p + (1 - tau) * tp)

    os.makedirs(out, exist_ok=True)
    params = dict(root.named_parameters())
    for n in names:
        np.save(os.path.join(out, n + ".npy"), params[n].detach().numpy().astype(np.float32))
        if not n.startswith("critic_target."):
            np.save(os.path.join(out, "grad." + n + ".npy"), params[n].grad.numpy().astype(np.float32))
    losses = [critic_loss.item(), actor_loss.item(), 0.5 * (q1 + q2).mean().item(), y.mean().item(),
              kl_sum, kl_weighted, l2]
    np.save(os.path.join(out, "losses.npy"), np.array(losses, dtype=np.float32))
    if kink[0] < 1e-5:
        print("warning: a ReLU input is within %.3g of its kink: the C++ gradients may differ there "
              "(choose another seed or update_index)" % kink[0], file=sys.stderr)
    print(out, "clamped actions:", policy_sample.clamped, "closest ReLU input to 0: %.3g" % kink[0], dict(zip(["critic_loss", "actor_loss", "q_mean", "target_mean", "kl", "kl_weighted", "l2"], losses)))


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: /usr/bin/python3 tools/golden/drqv2_update.py INPUT_DIR OUTPUT_DIR")
    torch.set_num_threads(1)
    main(sys.argv[1], sys.argv[2])
