#!/usr/bin/env python3
"""Your own PyTorch learner on hands.make: a small advantage actor-critic (Gaussian policy, a
conv encoder over both cameras plus proprioception) trained on reach-hard.

It shows what a loop on hands' vector env has to know:
  - observations are a dict of uint8 pixels (N, cams, 3, H, W) and float32 proprio (N, P);
  - autoreset is next-step: the step after an episode's end (terminated or truncated) only
    resets that env (its action is ignored, reward 0), so that step is no transition to learn
    from, and the observation it starts from is the finished episode's last one, which is what
    a truncated episode bootstraps from;
  - terminated (success, cube suite) does not bootstrap, truncated (time limit) does.

    PYTHONPATH=build/release/python /usr/bin/python3 python/examples/train_torch.py --updates 200
"""
import argparse

import numpy as np

import hands  # before torch: Debian's torch loads libGL, which MuJoCo 2.2 would render through (docs/python.md)
import torch
import torch.nn as nn


class ActorCritic(nn.Module):
    def __init__(self, cams: int, proprio: int, actions: int):
        super().__init__()
        self.encoder = nn.Sequential(
            nn.Conv2d(3 * cams, 32, 3, stride=2), nn.ReLU(),
            nn.Conv2d(32, 32, 3, stride=2), nn.ReLU(),
            nn.AdaptiveAvgPool2d(4), nn.Flatten())
        width = 32 * 4 * 4 + proprio
        self.mu = nn.Sequential(nn.Linear(width, 256), nn.ReLU(), nn.Linear(256, actions))
        self.value = nn.Sequential(nn.Linear(width, 256), nn.ReLU(), nn.Linear(256, 1))
        self.log_std = nn.Parameter(torch.full((actions,), -0.5))

    def forward(self, obs):
        # from_numpy shares the arrays' memory: with hands.make's default copy=True they are ours.
        pixels = torch.from_numpy(obs["pixels"]).flatten(1, 2).float().div_(255)  # (N, cams*3, H, W)
        h = torch.cat([self.encoder(pixels), torch.from_numpy(obs["proprio"])], dim=1)
        return self.mu(h), self.value(h).squeeze(1)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--task", default="reach-hard")
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--steps", type=int, default=32, help="agent steps per update")
    ap.add_argument("--updates", type=int, default=100)
    ap.add_argument("--episode-steps", type=int, default=0, help="0: the task's")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.manual_seed(args.seed)

    env = hands.make(args.task, args.envs, cameras=("h", "3"), size=args.size, seed=args.seed,
                     episode_steps=args.episode_steps)
    n = env.num_envs
    cams = env.single_observation_space["pixels"].shape[0]
    net = ActorCritic(cams, env.single_observation_space["proprio"].shape[0], env.single_action_space.shape[0])
    opt = torch.optim.Adam(net.parameters(), lr=3e-4)
    gamma = 0.99

    obs, info = env.reset(seed=args.seed)
    ended = np.zeros(n, dtype=bool)  # the last step ended the episode: the next one only resets
    returns_seen, successes_seen = [], []
    episode_return = np.zeros(n)
    for update in range(args.updates):
        logps, values, rewards, terminals, valid = [], [], [], [], []
        for _ in range(args.steps):
            mu, v = net(obs)
            dist = torch.distributions.Normal(mu, net.log_std.exp())
            action = dist.sample()
            obs, reward, terminated, truncated, info = env.step(action.clamp(-1, 1).numpy())
            logps.append(dist.log_prob(action).sum(1))
            values.append(v)
            rewards.append(torch.from_numpy(reward))
            terminals.append(torch.from_numpy(terminated).float())
            valid.append(torch.from_numpy(~ended))
            episode_return += reward
            ended = terminated | truncated
            for i in np.flatnonzero(ended):
                returns_seen.append(episode_return[i])
                successes_seen.append(bool(info["episode_success"][i]))
                episode_return[i] = 0
        with torch.no_grad():
            _, ret = net(obs)
        targets = []
        for t in reversed(range(args.steps)):
            if_valid = valid[t]
            # A reset step: its start observation is the previous episode's last; a truncated
            # episode bootstraps from its value, a terminated one from nothing.
            ret = torch.where(if_valid, rewards[t] + gamma * (1 - terminals[t]) * ret, values[t].detach())
            targets.append(ret)
        targets = torch.stack(targets[::-1])
        values, logps, mask = torch.stack(values), torch.stack(logps), torch.stack(valid).float()
        adv = (targets - values).detach()
        loss = ((-(logps * adv) + 0.5 * (targets - values) ** 2) * mask).sum() / mask.sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
        if returns_seen and (update + 1) % 10 == 0:
            print(f"update {update + 1}: {len(returns_seen)} episodes, mean return {np.mean(returns_seen[-50:]):.2f}, "
                  f"success {np.mean(successes_seen[-50:]):.2f}")
    print("done")
    return net


if __name__ == "__main__":
    main()
