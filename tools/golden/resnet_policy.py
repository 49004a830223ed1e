#!/usr/bin/python3
"""One training step of the DAgger ResNet-18 policy in PyTorch, independent of the C++ learner:
the golden reference of tests/learn/test_resnet_net.cpp (Golden*).

The network is written here from torchvision's resnet18 layout (torchvision is not in Debian's
python3-torch): conv1 7x7/2 pad 3 -> bn1 -> ReLU -> max-pool 3x3/2 pad 1 -> layer1..layer4 of
two BasicBlocks (3x3 convs pad 1, the first block of layers 2-4 with stride 2 and a
downsample = conv 1x1/2 + BN) -> adaptive average pool to 1x1 -> flatten, without fc; then
img_linear (C -> feature_dim), concatenated after the proprioception, an MLP of Linear + Tanh
("mlp.0", "mlp.2", ...), action_net (-> action_dim) = the Gaussian mean, and a learned
state-independent log_std. Loss = -mean log N(a | mean, exp(log_std)) - entropy_coef * entropy
(imitation's BC loss on SB3's DiagGaussianDistribution). BatchNorm in training mode (batch
statistics, running statistics updated with momentum 0.1), then one torch.optim.Adam step
(lr 1e-3, betas 0.9 / 0.999, eps 1e-8), then a forward in eval mode on the same batch.

Initialisation: SB3's ortho_init (orthogonal, gain sqrt(2) for every conv and Linear of the
features and the MLP, 0.01 for action_net, zero biases); then, so that the test sees more than
the identity, BatchNorm weights, biases and running statistics and log_std are drawn away from
their defaults (gamma in [0.5, 1.5], beta in +-0.2, running mean in +-0.2, running var in
[0.5, 2], log_std in +-0.3).

Writes OUT/input: meta.npy = [batch, height, width, base_width, feature_dim, proprio_dim,
action_dim, lr, entropy_coef, hidden...] (float32), obs.npy (B, H, W, 3) uint8 channels-last,
proprio.npy, actions.npy and every tensor before the step (<name>.npy, PyTorch layout); and
OUT/expected: every tensor after the step (running statistics after the training forward),
grad.<name>.npy (gradients of the step), mu.npy (training-mode mean), mu_eval.npy (eval-mode
mean after the step) and losses.npy = [loss, nll, entropy].

Regenerate the committed case (from the repository root, Debian's python3-torch; run
/usr/bin/python3, not another interpreter):

  /usr/bin/python3 tools/golden/resnet_policy.py tests/data/golden_resnet
"""
import math
import os
import sys

import numpy as np
import torch
import torch.nn as nn


class BasicBlock(nn.Module):
    def __init__(self, cin, cout, stride):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.downsample = None
        if stride != 1 or cin != cout:
            self.downsample = nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))

    def forward(self, x):
        out = torch.relu(self.bn1(self.conv1(x)))
        out = self.bn2(self.conv2(out))
        idn = x if self.downsample is None else self.downsample(x)
        return torch.relu(out + idn)


class ResNet18(nn.Module):
    def __init__(self, w):
        super().__init__()
        self.conv1 = nn.Conv2d(3, w, 7, 2, 3, bias=False)
        self.bn1 = nn.BatchNorm2d(w)
        self.maxpool = nn.MaxPool2d(3, 2, 1)
        c = w
        for i in range(4):
            cout = w << i
            s = 1 if i == 0 else 2
            setattr(self, "layer%d" % (i + 1), nn.Sequential(BasicBlock(c, cout, s), BasicBlock(cout, cout, 1)))
            c = cout
        self.out_channels = c

    def forward(self, x):
        x = self.maxpool(torch.relu(self.bn1(self.conv1(x))))
        for i in range(4):
            x = getattr(self, "layer%d" % (i + 1))(x)
        return torch.flatten(nn.functional.adaptive_avg_pool2d(x, 1), 1)


class Policy(nn.Module):
    def __init__(self, base_width, feature_dim, proprio_dim, hidden, action_dim):
        super().__init__()
        self.resnet = ResNet18(base_width)
        self.img_linear = nn.Linear(self.resnet.out_channels, feature_dim)
        mods, d = [], proprio_dim + feature_dim
        for h in hidden:
            mods += [nn.Linear(d, h), nn.Tanh()]
            d = h
        self.mlp = nn.Sequential(*mods)
        self.action_net = nn.Linear(d, action_dim)
        self.log_std = nn.Parameter(torch.zeros(action_dim))

    def forward(self, obs_u8, proprio):
        x = obs_u8.permute(0, 3, 1, 2).float() / 255.0
        f = self.img_linear(self.resnet(x))
        return self.action_net(self.mlp(torch.cat([proprio, f], dim=1)))


def ortho_init(policy):
    def init(m, gain):
        if isinstance(m, (nn.Linear, nn.Conv2d)):
            nn.init.orthogonal_(m.weight, gain=gain)
            if m.bias is not None:
                m.bias.data.fill_(0.0)
    for m in list(policy.resnet.modules()) + [policy.img_linear] + list(policy.mlp.modules()):
        init(m, math.sqrt(2))
    init(policy.action_net, 0.01)


def main():
    out = sys.argv[1]
    batch, height, width, base, feat, proprio_dim, action_dim = 4, 84, 84, 8, 64, 6, 4
    hidden, lr, ent_coef = [32, 32], 1e-3, 1e-3
    torch.manual_seed(16)
    gen = np.random.default_rng(16)
    policy = Policy(base, feat, proprio_dim, hidden, action_dim)
    ortho_init(policy)
    with torch.no_grad():
        for m in policy.modules():
            if isinstance(m, nn.BatchNorm2d):
                n = m.num_features
                m.weight.copy_(torch.from_numpy(gen.uniform(0.5, 1.5, n).astype(np.float32)))
                m.bias.copy_(torch.from_numpy(gen.uniform(-0.2, 0.2, n).astype(np.float32)))
                m.running_mean.copy_(torch.from_numpy(gen.uniform(-0.2, 0.2, n).astype(np.float32)))
                m.running_var.copy_(torch.from_numpy(gen.uniform(0.5, 2.0, n).astype(np.float32)))
        policy.log_std.copy_(torch.from_numpy(gen.uniform(-0.3, 0.3, action_dim).astype(np.float32)))

    # A smooth image plus noise (natural-ish statistics) rather than pure noise.
    yy, xx = np.meshgrid(np.arange(height), np.arange(width), indexing="ij")
    obs = np.empty((batch, height, width, 3), np.uint8)
    for b in range(batch):
        for c in range(3):
            base_img = 128 + 80 * np.sin(xx / (5.0 + b + c) + yy / (7.0 + 2 * c) + b)
            obs[b, :, :, c] = np.clip(base_img + gen.normal(0, 20, (height, width)), 0, 255).astype(np.uint8)
    proprio = gen.normal(0, 1, (batch, proprio_dim)).astype(np.float32)
    actions = gen.uniform(-1, 1, (batch, action_dim)).astype(np.float32)

    names = list(policy.state_dict().keys())
    names = [n for n in names if not n.endswith("num_batches_tracked")]
    inp, exp = os.path.join(out, "input"), os.path.join(out, "expected")
    os.makedirs(inp, exist_ok=True)
    os.makedirs(exp, exist_ok=True)
    meta = [batch, height, width, base, feat, proprio_dim, action_dim, lr, ent_coef] + hidden
    np.save(os.path.join(inp, "meta.npy"), np.array(meta, np.float32))
    np.save(os.path.join(inp, "obs.npy"), obs)
    np.save(os.path.join(inp, "proprio.npy"), proprio)
    np.save(os.path.join(inp, "actions.npy"), actions)
    sd = policy.state_dict()
    for n in names:
        np.save(os.path.join(inp, n + ".npy"), sd[n].detach().numpy().astype(np.float32))

    # Kinks: ReLU / max-pool inputs within 1e-5 of a decision make the comparison fragile.
    near = [0]

    def hook(_m, _i, o):
        near[0] += int((o.abs() < 1e-5).sum())
    policy.train()
    mu = policy(torch.from_numpy(obs), torch.from_numpy(proprio))
    std = torch.exp(policy.log_std)
    dist = torch.distributions.Normal(mu, std)
    logp = dist.log_prob(torch.from_numpy(actions)).sum(dim=1)
    entropy = dist.entropy().sum(dim=1)
    nll = -logp.mean()
    ent = entropy.mean()
    loss = nll - ent_coef * ent
    opt = torch.optim.Adam(policy.parameters(), lr=lr, betas=(0.9, 0.999), eps=1e-8)
    opt.zero_grad()
    loss.backward()
    params = dict(policy.named_parameters())
    for n, p in params.items():
        np.save(os.path.join(exp, "grad." + n + ".npy"), p.grad.detach().numpy().astype(np.float32))
    opt.step()
    sd = policy.state_dict()
    for n in names:
        np.save(os.path.join(exp, n + ".npy"), sd[n].detach().numpy().astype(np.float32))
    np.save(os.path.join(exp, "mu.npy"), mu.detach().numpy().astype(np.float32))
    np.save(os.path.join(exp, "losses.npy"), np.array([loss.item(), nll.item(), ent.item()], np.float32))
    policy.eval()
    for m in policy.modules():
        if isinstance(m, (nn.BatchNorm2d,)):
            m.register_forward_hook(hook)
    with torch.no_grad():
        mu_eval = policy(torch.from_numpy(obs), torch.from_numpy(proprio))
    np.save(os.path.join(exp, "mu_eval.npy"), mu_eval.numpy().astype(np.float32))
    print("loss %.6f nll %.6f entropy %.6f; %d BatchNorm outputs (eval) within 1e-5 of zero"
          % (loss.item(), nll.item(), ent.item(), near[0]))


if __name__ == "__main__":
    main()
