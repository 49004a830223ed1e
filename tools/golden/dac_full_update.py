#!/usr/bin/python3
"""One whole DAC update (Kostrikov et al. 2019, with a TD3 learner and DrQ shifts, as this project
defines it: README "DAC", learn/agents/dac.hpp) in PyTorch, written from the math and independent
of the C++ learner: the golden reference of tests/learn/test_dac.cpp (DacGolden.FullUpdate).

It reads a directory written by `hands export learner=dac` (tools/interchange.hpp export_dac:
every parameter in PyTorch's layout + manifest.json; the batch's unshifted frame stacks with their
shifts, absorbing flags, actions, discounts, and the exact noise the C++ update uses: the
standard normals of the target policy smoothing and the penalty's mixing weights) and performs

  augmentation: each stack replicate-padded by `pad` and cut H x W at its (dy, dx);
  features: per camera z = tanh(LayerNorm(Linear(convs(x / 255 - 0.5)))), the online encoder on
    obs and expert obs, the target encoder on next obs; repr = [z_0 (1 - f) | ... | f] with f the
    row's absorbing flag (an absorbing state's features are 0, and get no gradient);
  discriminator step: h = MLP(repr + action -> 1) on the detached rows x_e = [repr_e, a_e] and
    x_p = [repr_p, a]; loss = mean softplus(-h(x_e)) + mean softplus(h(x_p))
    + gp_weight * mean (|grad_x h(x_mix)| - 1)^2 with x_mix = u x_e + (1 - u) x_p, the input
    gradient by autograd with create_graph=True; Adam on the discriminator;
  reward r = log D - log(1 - D) = h(x_p) of the updated discriminator;
  critic target y = r + discount * min(Q1', Q2')(repr_n, a'),
    a' = clamp(tanh(pi'(repr_n)) + clamp(target_noise * eps, +-target_clip), +-1), pi' and Q' the
    target actor and critic, all without gradient;
  critic step: MSE(Q1(repr_p, a), y) + MSE(Q2(repr_p, a), y), its gradient into the critic and
    through the features into every online encoder (convs, trunk, LayerNorm); one Adam for the
    critic and one per encoder;
  if update_index % actor_every == 0, actor step: -mean Q1(repr_p', tanh(pi(repr_p'))) with the
    updated critic on the detached pre-step features (the actor never trains the encoder);
    Adam on the actor;
  if update_index % target_every == 0, soft update (tau) of each target encoder, the target
    critic and the target actor,

with Adam (lr from the manifest, betas 0.9 / 0.999, eps 1e-8) from the exported (zero) state, and
writes into OUT every parameter after the update (the input's names), grad.<name>.npy for the
gradient each optimiser stepped with (discriminator, encoders, critic, actor) and losses.npy =
[disc_loss, penalty, grad_norm, expert_d, policy_d, reward_mean, critic_loss, q_mean,
target_mean, actor_loss]. It warns when a ReLU input lies within 1e-5 of its kink (the two
implementations may then take different branches) and when a discriminator gradient is so small
that its Adam step's sign is rounding (the reward and all after it would differ).

Regenerate the committed case (repository root; Debian's python3-torch, run /usr/bin/python3):

  cmake --build build/release --target hands
  d=tests/data/golden/dac-h+3
  ./build/release/hands export learner=dac out=$d/input agent=h+3 size=20 feature_dim=6 \\
      hidden=16 disc_hidden=12 filters=8 batch=8 seed=4 update_index=6 target_noise=0.4 \\
      actor_gain=4 perturb=0.05
  /usr/bin/python3 tools/golden/dac_full_update.py $d/input $d/expected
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
    """x / 255 - 0.5 -> conv 3x3 (stride 2) -> ReLU -> (conv 3x3 -> ReLU) ... -> flatten (f, y, x)
    -> Linear -> LayerNorm -> tanh."""

    def __init__(self, channels, filters, layers, size, out):
        super().__init__()
        mods, (h, w), c = [], size, channels
        for i in range(layers):
            s = 2 if i == 0 else 1
            mods += [nn.Conv2d(c, filters, 3, stride=s), nn.ReLU()]
            h, w, c = (h - 3) // s + 1, (w - 3) // s + 1, filters
        self.convs = nn.Sequential(*mods)
        self.trunk = nn.Sequential(nn.Linear(c * h * w, out), nn.LayerNorm(out, eps=1e-5), nn.Tanh())

    def forward(self, obs):
        h = self.convs(obs.float() / 255.0 - 0.5)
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
    def __init__(self, x, h):
        super().__init__()
        self.Q1 = mlp(x, h, 1)
        self.Q2 = mlp(x, h, 1)

    def forward(self, repr_, a):
        x = torch.cat([repr_, a], dim=1)
        return self.Q1(x).squeeze(1), self.Q2(x).squeeze(1)


def shift(stacks, shifts, pad):
    """stacks (B, C, H, W) uint8, shifts (B, 2) as (dx, dy) in [0, 2 pad]: replicate-pad by pad,
    then the H x W window at row dy, column dx."""
    H, W = stacks.shape[2], stacks.shape[3]
    padded = F.pad(stacks.float(), (pad, pad, pad, pad), mode="replicate")
    rows = [padded[b, :, dy:dy + H, dx:dx + W] for b, (dx, dy) in enumerate(shifts.tolist())]
    return torch.stack(rows).to(torch.uint8)


def main(inp, out):
    man = json.load(open(os.path.join(inp, "manifest.json")))
    assert man["format"] == "hands-dac-params-1", man["format"]
    cfg = man["config"]
    bj = json.load(open(os.path.join(inp, "batch.json")))
    assert all(s["adam_steps"] == 0 for s in man["stores"]), "the script's Adam starts from zero state"
    torch.manual_seed(0)  # nothing is random here; the modules' own init is overwritten

    cams, fdim, stack, adim = cfg["cameras"], cfg["feature_dim"], cfg["frame_stack"], cfg["action_dim"]
    absorbing = cfg["absorbing"]
    rdim = len(cams) * fdim + (1 if absorbing else 0)
    size = (cfg["height"], cfg["width"])

    root = nn.Module()
    encs, tencs = [], []
    for c in cams:
        for tag, lst in (("", encs), ("_target", tencs)):
            e = Encoder(3 * stack, cfg["filters"], cfg["encoder_layers"], size, fdim)
            root.add_module("encoder_" + c + tag, e)
            lst.append(e)
    root.actor = Actor(rdim, cfg["actor_hidden"], adim)
    root.actor_target = Actor(rdim, cfg["actor_hidden"], adim)
    root.critic = Critic(rdim + adim, cfg["critic_hidden"])
    root.critic_target = Critic(rdim + adim, cfg["critic_hidden"])
    root.discriminator = mlp(rdim + adim, cfg["disc_hidden"], 1)
    params = dict(root.named_parameters())
    names = [t["name"] for t in man["tensors"]]
    assert sorted(names) == sorted(params), sorted(set(names) ^ set(params))
    with torch.no_grad():
        for n in names:
            v = load(inp, n)
            assert tuple(v.shape) == tuple(params[n].shape), n
            params[n].copy_(v)

    kink = [float("inf")]

    def relu_input(module, inputs):
        kink[0] = min(kink[0], inputs[0].detach().abs().min().item())

    for m in root.modules():
        if isinstance(m, nn.ReLU):
            m.register_forward_pre_hook(relu_input)

    lr = cfg["lr"]

    def adam(module):
        return torch.optim.Adam(module.parameters(), lr=lr, betas=(0.9, 0.999), eps=1e-8)

    disc_opt, critic_opt, actor_opt = adam(root.discriminator), adam(root.critic), adam(root.actor)
    enc_opts = [adam(e) for e in encs]

    # ---- the batch ---------------------------------------------------------------------------
    pad = bj["pad"]
    images = {}
    for c in cams:
        for kind in ("obs", "next", "expert"):
            frames = load(inp, "batch.frames_%s_%s" % (kind, c), np.uint8)
            shifts = load(inp, "batch.shifts_%s_%s" % (kind, c), np.int32)
            images[kind, c] = shift(frames, shifts, pad)
    obs_abs, next_abs, exp_abs = load(inp, "batch.obs_abs"), load(inp, "batch.next_abs"), load(inp, "batch.exp_abs")
    action, exp_action, discount = load(inp, "batch.action"), load(inp, "batch.exp_action"), load(inp, "batch.discount")
    eps, u = load(inp, "noise.target"), load(inp, "noise.mix")
    update_index = bj["update_index"]

    def represent(zs, flag):
        keep = (1.0 - flag)[:, None]
        return torch.cat([z * keep for z in zs] + ([flag[:, None]] if absorbing else []), dim=1)

    repr_p = represent([encs[i](images["obs", c]) for i, c in enumerate(cams)], obs_abs)
    with torch.no_grad():
        repr_e = represent([encs[i](images["expert", c]) for i, c in enumerate(cams)], exp_abs)
        repr_n = represent([tencs[i](images["next", c]) for i, c in enumerate(cams)], next_abs)
    grads = {}

    def keep_grads(prefix):
        for n, p in root.named_parameters():
            if n.startswith(prefix):
                grads[n] = p.grad.detach().clone()

    # ---- discriminator -----------------------------------------------------------------------
    disc = root.discriminator
    x_p = torch.cat([repr_p.detach(), action], dim=1)
    x_e = torch.cat([repr_e, exp_action], dim=1)
    h_e, h_p = disc(x_e).squeeze(1), disc(x_p).squeeze(1)
    bce = F.softplus(-h_e).mean() + F.softplus(h_p).mean()
    x_mix = (u[:, None] * x_e + (1 - u[:, None]) * x_p).requires_grad_(True)
    g, = torch.autograd.grad(disc(x_mix).sum(), x_mix, create_graph=True)
    norm = g.norm(dim=1)
    penalty = cfg["gp_weight"] * ((norm - 1) ** 2).mean()
    disc_loss = bce + penalty
    disc_opt.zero_grad(set_to_none=False)
    disc_loss.backward()
    keep_grads("discriminator.")
    disc_opt.step()
    # A gradient within fp32 rounding of 0 (relative to its tensor's largest) steps either way:
    # the reward and everything after it would then differ between implementations.
    disc_floor = min((v.abs()[v != 0].min() / v.abs().max()).item() for v in
                     (grads[n] for n in grads) if (v != 0).any())

    # ---- reward and critic target ------------------------------------------------------------
    with torch.no_grad():
        reward = disc(x_p).squeeze(1)
        noise = torch.clamp(cfg["target_noise"] * eps, -cfg["target_clip"], cfg["target_clip"])
        pre = torch.tanh(root.actor_target.policy(repr_n)) + noise
        a_next = torch.clamp(pre, -1.0, 1.0)
        tq1, tq2 = root.critic_target(repr_n, a_next)
        y = reward + discount * torch.min(tq1, tq2)
    noise_clipped = int((noise.abs() == cfg["target_clip"]).sum())
    actions_clamped = int((a_next != pre).sum())

    # ---- critic + encoders -------------------------------------------------------------------
    q1, q2 = root.critic(repr_p, action)
    critic_loss = F.mse_loss(q1, y) + F.mse_loss(q2, y)
    for o in enc_opts + [critic_opt]:
        o.zero_grad(set_to_none=False)
    critic_loss.backward()
    keep_grads("critic.")
    for c in cams:
        keep_grads("encoder_%s." % c)
    critic_opt.step()
    for o in enc_opts:
        o.step()

    # ---- actor (delayed) ---------------------------------------------------------------------
    actor_loss = 0.0
    if update_index % cfg["actor_every"] == 0:
        r = repr_p.detach()
        a = root.actor(r)
        actor_loss_t = -root.critic.Q1(torch.cat([r, a], dim=1)).mean()
        actor_opt.zero_grad(set_to_none=False)
        actor_loss_t.backward()
        keep_grads("actor.")
        actor_opt.step()
        actor_loss = actor_loss_t.item()

    # ---- soft target update (delayed) --------------------------------------------------------
    if update_index % cfg["target_every"] == 0:
        tau = cfg["tau"]
        pairs = list(zip(encs, tencs)) + [(root.critic, root.critic_target), (root.actor, root.actor_target)]
        with torch.no_grad():
            for online, target in pairs:
                for p, tp in zip(online.parameters(), target.parameters()):
                    tp.copy_(tau * p + (1 - tau) * tp)

    os.makedirs(out, exist_ok=True)
    params = dict(root.named_parameters())
    for n in names:
        np.save(os.path.join(out, n + ".npy"), params[n].detach().numpy().astype(np.float32))
    for n, v in grads.items():
        np.save(os.path.join(out, "grad." + n + ".npy"), v.numpy().astype(np.float32))
    losses = [disc_loss.item(), penalty.item(), norm.mean().item(), torch.sigmoid(h_e).mean().item(),
              torch.sigmoid(h_p).mean().item(), reward.mean().item(), critic_loss.item(),
              0.5 * (q1 + q2).mean().item(), y.mean().item(), actor_loss]
    np.save(os.path.join(out, "losses.npy"), np.array(losses, dtype=np.float32))
    if kink[0] < 1e-5:
        print("warning: a ReLU input is within %.3g of its kink: the C++ gradients may differ there "
              "(choose another seed or update_index)" % kink[0], file=sys.stderr)
    if disc_floor < 1e-5:
        print("warning: a discriminator gradient is %.3g of its tensor's largest, within the C++ test's "
              "gradient tolerance (1e-5 of the largest): its Adam step's sign is at the rounding floor "
              "(choose another seed)" % disc_floor, file=sys.stderr)
    labels = ["disc_loss", "penalty", "grad_norm", "expert_d", "policy_d", "reward_mean", "critic_loss",
              "q_mean", "target_mean", "actor_loss"]
    print(out, "absorbing rows: obs %d next %d expert %d;" % (int(obs_abs.sum()), int(next_abs.sum()), int(exp_abs.sum())),
          "smoothing noise clipped %d, target actions clamped %d;" % (noise_clipped, actions_clamped),
          "closest ReLU input to 0: %.3g; smallest discriminator gradient %.3g of its tensor's max"
          % (kink[0], disc_floor))
    print(dict(zip(labels, losses)))


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: /usr/bin/python3 tools/golden/dac_full_update.py INPUT_DIR OUTPUT_DIR")
    torch.set_num_threads(1)
    main(sys.argv[1], sys.argv[2])
