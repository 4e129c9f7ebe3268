"""Train a small shared policy with PPO (plain PyTorch) on a 3-agent mission and plot its
learning curve against the paper's switching law run as an expert.

    pip install -e ".[rl]" torch
    python examples/train_ppo.py --minutes 3 --out ppo.png

Not run in CI (it needs PyTorch). Every agent runs the same policy on its own observation
(decentralised execution, parameter sharing); the reward is the team's −ΔJ, divided by J(0) so
that an episode's return is the fraction of the initial cost removed. The curves are each
update's final cost J(T) / J(0), with sampled actions (the training episodes' mean) and with
the policy's mean action; the expert's and a random policy's are drawn beside them.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from torch import nn

import dfswarm as dfs
from dfswarm.envs import ParallelSwarmEnv, expert_policy

KEYS = ("velocity", "heading", "descent", "coverage", "pull", "error", "desired",
        "neighbours", "neighbour_mask")  # fmt: skip


def mission() -> dfs.Scenario:
    """Three agents, three targets (Eq. 19 DFs), switching law; 20 s at dt = 0.1 s."""
    fp = dfs.GaussianFootprint(amplitude=1.0, sigma=1.0, radius=2.0)
    targets = [dfs.Target(fp, p) for p in ((4.0, 4.0), (-5.0, 3.0), (1.0, -5.0))]
    return dfs.Scenario(
        grid=dfs.Grid(((-10.0, 10.0), (-10.0, 10.0)), 0.25),
        agents=[dfs.AgentGroup(np.array([[-2.0, -1.0], [0.0, 1.5], [2.5, -1.0]]), fp)],
        tasks=[dfs.Task("task", targets=targets)],
        law=dfs.SwitchingLaw(potential=dfs.PotentialLaw(beta=4.0)),
        dt=0.1,
        duration=20.0,
        name="three",
    )


def make_env() -> ParallelSwarmEnv:
    return ParallelSwarmEnv(mission(), patch=7, neighbours=2, speed_limit=3.0)


def flat(o: dict) -> np.ndarray:
    return np.concatenate([np.ravel(o[k]) for k in KEYS]).astype(np.float32)


class Normalizer(nn.Module):
    """Per-feature running mean and variance: the observations' scales differ by orders of
    magnitude (the far-field pull is ~1e-2, patches ~1)."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("var", torch.ones(dim))
        self.register_buffer("count", torch.tensor(1e-4))

    def update(self, x: torch.Tensor) -> None:
        n, m, v = len(x), x.mean(0), x.var(0, unbiased=False)
        tot = self.count + n
        delta = m - self.mean
        self.mean += delta * n / tot
        self.var = (self.var * self.count + v * n + delta**2 * self.count * n / tot) / tot
        self.count = tot

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.clamp((x - self.mean) / torch.sqrt(self.var + 1e-8), -10, 10)


class Policy(nn.Module):
    """Gaussian policy and value function on one agent's flat observation."""

    def __init__(self, dim: int, speed: float) -> None:
        super().__init__()
        self.speed = speed
        self.norm = Normalizer(dim)
        self.pi = nn.Sequential(nn.Linear(dim, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(),
                                nn.Linear(64, 2))  # fmt: skip
        self.v = nn.Sequential(nn.Linear(dim, 64), nn.Tanh(), nn.Linear(64, 1))
        self.log_std = nn.Parameter(torch.full((2,), -1.0))

    def dist(self, x):
        x = self.norm(x)
        return torch.distributions.Normal(self.pi(x), self.log_std.exp()), self.v(x)[..., 0]


def rollout(env, policy, j0: float, episodes: int):
    """Run whole episodes; returns per-step tensors (agents stacked) and final costs."""
    obs_l, act_l, logp_l, rew_l, val_l, done_l, finals = [], [], [], [], [], [], []
    for _ in range(episodes):
        obs, _ = env.reset()
        while env.agents:
            names = list(env.agents)
            x = torch.as_tensor(np.stack([flat(obs[a]) for a in names]))
            with torch.no_grad():
                d, v = policy.dist(x)
                a = d.sample()
            act = {n: (policy.speed * torch.tanh(a[i])).numpy() for i, n in enumerate(names)}
            obs, rew, term, trunc, _ = env.step(act)
            obs_l.append(x)
            act_l.append(a)
            logp_l.append(d.log_prob(a).sum(-1))
            val_l.append(v)
            rew_l.append(torch.tensor([rew[n] / j0 for n in names], dtype=torch.float32))
            done_l.append(torch.tensor([term[n] or trunc[n] for n in names], dtype=torch.float32))
        finals.append(env.cost / j0)
    return obs_l, act_l, logp_l, rew_l, val_l, done_l, finals


def advantages(rew, val, done, gamma=0.99, lam=0.95):
    """GAE over a list of per-step agent vectors (fixed agent set per episode)."""
    adv, last = [], torch.zeros_like(rew[-1])
    for t in reversed(range(len(rew))):
        nxt = torch.zeros_like(val[t]) if t + 1 == len(rew) else val[t + 1]
        nonterminal = 1.0 - done[t]
        delta = rew[t] + gamma * nxt * nonterminal - val[t]
        last = delta + gamma * lam * nonterminal * last
        adv.append(last)
    adv.reverse()
    return adv


def greedy(env, policy):
    """The trained policy without exploration noise (its mean action)."""

    def act(obs):
        names = list(env.agents)
        x = torch.as_tensor(np.stack([flat(obs[a]) for a in names]))
        with torch.no_grad():
            mean = policy.dist(x)[0].mean
        return {n: (policy.speed * torch.tanh(mean[i])).numpy() for i, n in enumerate(names)}

    return act


def run_policy(env, policy_fn) -> float:
    obs, _ = env.reset()
    j0 = env.cost
    while env.agents:
        obs, *_ = env.step(policy_fn(obs))
    return env.cost / j0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=3.0, help="training time budget")
    ap.add_argument("--out", default="ppo_learning_curve.png", help="figure to write")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    torch.manual_seed(args.seed)
    torch.set_num_threads(1)  # small networks: threads cost more than they give
    env = make_env()
    env.reset(seed=args.seed)
    j0 = env.cost
    expert = run_policy(env, expert_policy(env))
    rand = run_policy(env, lambda o: {a: env.action_space(a).sample() for a in env.agents})
    print(f"J(0) = {j0:.3f}; final J/J(0): expert {expert:.4f}, random {rand:.4f}")

    dim = flat(env.reset()[0]["agent_0"]).size
    policy = Policy(dim, speed=3.0)
    opt = torch.optim.Adam(policy.parameters(), lr=1e-3)
    curve, steps, t0 = [], 0, time.perf_counter()
    while time.perf_counter() - t0 < 60 * args.minutes:
        obs_l, act_l, logp_l, rew_l, val_l, done_l, finals = rollout(env, policy, j0, 4)
        adv = advantages(rew_l, val_l, done_l)
        ret = torch.cat([a + v for a, v in zip(adv, val_l, strict=True)])
        adv = torch.cat(adv)
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        x, a, logp_old = torch.cat(obs_l), torch.cat(act_l), torch.cat(logp_l)
        for _ in range(8):  # PPO epochs over minibatches
            for idx in torch.randperm(len(x)).split(256):
                d, v = policy.dist(x[idx])
                ratio = (d.log_prob(a[idx]).sum(-1) - logp_old[idx]).exp()
                clip = torch.clamp(ratio, 0.8, 1.2)
                loss_pi = -torch.min(ratio * adv[idx], clip * adv[idx]).mean()
                loss_v = ((v - ret[idx]) ** 2).mean()
                loss = loss_pi + 0.5 * loss_v - 1e-3 * d.entropy().sum(-1).mean()
                opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
                opt.step()
        policy.norm.update(x)  # after the epochs, so that their ratios start at 1
        steps += len(rew_l)
        curve.append((steps, float(np.mean(finals)), run_policy(env, greedy(env, policy))))
        print(f"{time.perf_counter() - t0:6.0f} s  {steps:7d} env steps  final J/J(0): "
              f"sampled {curve[-1][1]:.4f}, mean action {curve[-1][2]:.4f}")  # fmt: skip

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    s, c, g = np.array(curve).T
    ax.plot(s, c, label="PPO, sampled actions")
    ax.plot(s, g, label="PPO, mean action")
    ax.axhline(expert, color="k", ls="--", label="switching law (expert)")
    ax.axhline(rand, color="tab:red", ls=":", label="random")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("final cost J(T) / J(0)")
    ax.set_ylim(-0.02, 1.1)
    ax.set_title("3 agents, 3 targets")
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
