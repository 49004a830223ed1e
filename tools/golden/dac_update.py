#!/usr/bin/python3
"""The DAC discriminator step in PyTorch, independent of the C++ learner: the golden reference of
tests/learn/test_dac.cpp (DacGolden.DiscriminatorStep).

The discriminator is h = MLP(in -> H -> H -> 1, ReLU) on (feature, action) rows, D = sigmoid(h).
One case from a seed: PyTorch's default Linear init, expert rows x_e, policy rows x_p and the
mixing weights u ~ U(0, 1) per row; the objective

  loss = mean softplus(-h(x_e)) + mean softplus(h(x_p))
         + lambda * mean (|grad_x h(x_mix)| - 1)^2,   x_mix = u x_e + (1 - u) x_p,

with the input gradient taken by autograd with create_graph=True (the double backward the C++
derives in closed form, learn::gradient_penalty), its parameter gradients, and one Adam step
(lr 1e-3, PyTorch defaults). Writes CASE/{W1,b1,W2,b2,W3,b3,x_e,x_p,u}.npy (inputs),
CASE/grad.<name>.npy, CASE/after.<name>.npy and CASE/losses.npy = [loss, bce, penalty,
mean |grad_x h(x_mix)|].

Regenerate the committed case (repository root; Debian's python3-torch, run /usr/bin/python3):

  /usr/bin/python3 tools/golden/dac_update.py tests/data/golden/dac-disc 17
"""
import os
import sys

import numpy as np
import torch
import torch.nn.functional as F


def main():
    out, seed = sys.argv[1], int(sys.argv[2])
    torch.manual_seed(seed)
    n, feat, act, hidden, lam = 64, 64 + 1, 4, 128, 10.0
    inp = feat + act
    mlp = torch.nn.Sequential(torch.nn.Linear(inp, hidden), torch.nn.ReLU(),
                              torch.nn.Linear(hidden, hidden), torch.nn.ReLU(),
                              torch.nn.Linear(hidden, 1))
    # Features as the trunk's tanh outputs, an absorbing flag column (a few rows absorbing, their
    # features 0), actions in [-1, 1].
    def rows():
        z = torch.tanh(torch.randn(n, feat - 1))
        flag = (torch.rand(n, 1) < 0.1).float()
        z = z * (1 - flag)
        a = torch.rand(n, act) * 2 - 1
        return torch.cat([z, flag, a], 1)
    x_e, x_p = rows(), rows()
    u = torch.rand(n)
    os.makedirs(out, exist_ok=True)
    names = ["W1", "b1", "W2", "b2", "W3", "b3"]
    params = [mlp[0].weight, mlp[0].bias, mlp[2].weight, mlp[2].bias, mlp[4].weight, mlp[4].bias]
    for name, p in zip(names, params):
        np.save(os.path.join(out, name + ".npy"), p.detach().numpy().astype(np.float32))
    for name, t in [("x_e", x_e), ("x_p", x_p), ("u", u)]:
        np.save(os.path.join(out, name + ".npy"), t.numpy().astype(np.float32))

    opt = torch.optim.Adam(mlp.parameters(), lr=1e-3)
    opt.zero_grad()
    h_e, h_p = mlp(x_e).squeeze(1), mlp(x_p).squeeze(1)
    bce = F.softplus(-h_e).mean() + F.softplus(h_p).mean()
    x_mix = (u[:, None] * x_e + (1 - u[:, None]) * x_p).requires_grad_(True)
    h_mix = mlp(x_mix)
    g, = torch.autograd.grad(h_mix.sum(), x_mix, create_graph=True)
    norm = g.norm(dim=1)
    penalty = lam * ((norm - 1) ** 2).mean()
    loss = bce + penalty
    loss.backward()
    for name, p in zip(names, params):
        np.save(os.path.join(out, "grad." + name + ".npy"), p.grad.numpy().astype(np.float32))
    opt.step()
    for name, p in zip(names, params):
        np.save(os.path.join(out, "after." + name + ".npy"), p.detach().numpy().astype(np.float32))
    np.save(os.path.join(out, "losses.npy"),
            np.array([loss.item(), bce.item(), penalty.item(), norm.mean().item()], dtype=np.float32))
    print(f"{out}: loss {loss.item():.6f} bce {bce.item():.6f} penalty {penalty.item():.6f} "
          f"|g| {norm.mean().item():.4f}")


if __name__ == "__main__":
    main()
