"""Train a shared PPO policy (plain PyTorch) on generated missions, stepped together by
``VectorSwarmEnv``, and compare it on 100 held-out missions with the paper's laws.

    pip install -e ".[rl]" torch
    python examples/train_vector_ppo.py --minutes 10 --out docs/vector_ppo.png
    python examples/train_vector_ppo.py --baselines-only   # the laws alone: no torch needed

Not run in CI (training needs PyTorch, which is not a dfswarm dependency). Missions: Fig. 4a's
five agents and five targets on 50 × 50 cells, random starts and targets (a new mission every
episode), vehicles limited to 3 units/s, 20 s at dt = 0.1 s. Every agent runs the same policy
on its own observation (parameter sharing); the reward is the team's −ΔJ / J(0). Evaluation,
on 100 missions the training never saw (another generator seed), of the policy's mean action,
the switching law and the potential-field law (both batched, with the same speed limit) and
optimal assignment (Hungarian matching, then go-to-goal; mission by mission with
``Simulator``, the same speed limit): final J / J(0), the time to 90 % (J ≤ 0.1 J(0)) and
the mean path length per agent.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

import dfswarm as dfs
from dfswarm.sim.batch import BatchSim, MissionGenerator
from dfswarm.sim.simulator import Simulator

KEYS = ("velocity", "heading", "descent", "coverage", "pull", "demand_near", "error", "desired",
        "neighbours", "neighbour_mask")  # fmt: skip
SPEED = 3.0


def template(law=None) -> dfs.Scenario:
    sc = dfs.load_scenario("fig4a")
    g = dataclasses.replace(sc.agents[0], max_speed=SPEED)
    sc = dataclasses.replace(sc, grid=dfs.Grid(sc.grid.bounds, 0.4), agents=[g], dt=0.1,
                             duration=20.0)  # fmt: skip
    return sc if law is None else dataclasses.replace(sc, law=law)


def flat(obs: dict) -> np.ndarray:
    """(B, N, dim) float32: each agent's observation, flattened."""
    b, n = obs["velocity"].shape[:2]
    return np.concatenate([np.asarray(obs[k]).reshape(b, n, -1) for k in KEYS], axis=2)


def make_policy(dim: int):
    """Gaussian policy and value function on one agent's flat observation (normalised)."""
    import torch
    from torch import nn

    class Policy(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.register_buffer("mean", torch.zeros(dim))
            self.register_buffer("std", torch.ones(dim))
            self.pi = nn.Sequential(nn.Linear(dim, 128), nn.Tanh(), nn.Linear(128, 64),
                                    nn.Tanh(), nn.Linear(64, 2))  # fmt: skip
            self.v = nn.Sequential(nn.Linear(dim, 128), nn.Tanh(), nn.Linear(128, 1))
            self.log_std = nn.Parameter(torch.full((2,), -0.5))

        def dist(self, x):
            x = torch.clamp((x - self.mean) / self.std, -10, 10)
            return torch.distributions.Normal(self.pi(x), self.log_std.exp()), self.v(x)[..., 0]

    return Policy()


def train(minutes: float, batch: int, seed: int):
    """PPO for ``minutes`` on ``batch`` generated missions at once: (policy, learning curve)."""
    import torch
    from torch import nn

    from dfswarm.envs import VectorSwarmEnv

    env = VectorSwarmEnv(template(), batch, seed=seed)
    obs, info = env.reset()
    steps_per_ep = env.missions.batch.steps[0]
    x0 = flat(obs)
    policy = make_policy(x0.shape[2])
    policy.mean[:] = torch.as_tensor(x0.reshape(-1, x0.shape[2]).mean(0))
    policy.std[:] = torch.as_tensor(x0.reshape(-1, x0.shape[2]).std(0) + 1e-3)
    opt = torch.optim.Adam(policy.parameters(), lr=3e-4)
    curve, total, t0 = [], 0, time.perf_counter()
    j0 = info["cost"].copy()
    while time.perf_counter() - t0 < 60 * minutes:
        xs, acts, logps, vals, rews = [], [], [], [], []
        finals = None
        for t in range(steps_per_ep):  # one episode of every copy (they end together)
            x = torch.as_tensor(flat(obs))
            with torch.no_grad():
                d, v = policy.dist(x)
                a = d.sample()
            act = (SPEED * torch.tanh(a)).numpy()
            obs, rew, _, _, info = env.step(act)
            xs.append(x)
            acts.append(a)
            logps.append(d.log_prob(a).sum(-1))
            vals.append(v)
            rews.append(torch.as_tensor(np.repeat((rew / j0)[:, None], 5, 1)))
            if t == steps_per_ep - 1:
                finals = np.array([f["cost"] for f in info["final_info"]]) / j0
        j0 = info["cost"].copy()  # the next episode's missions
        total += batch * steps_per_ep
        adv, last = [], torch.zeros_like(rews[0])
        for t in reversed(range(steps_per_ep)):
            nxt = vals[t + 1] if t + 1 < steps_per_ep else torch.zeros_like(vals[t])
            delta = rews[t] + 0.99 * nxt - vals[t]
            last = delta + 0.99 * 0.95 * last
            adv.append(last)
        adv.reverse()
        ret = torch.stack([a + v for a, v in zip(adv, vals, strict=True)]).reshape(-1)
        A = torch.stack(adv).reshape(-1)
        A = (A - A.mean()) / (A.std() + 1e-8)
        X = torch.stack(xs).reshape(-1, xs[0].shape[-1])
        Ac, Lp = torch.stack(acts).reshape(-1, 2), torch.stack(logps).reshape(-1)
        for _ in range(4):
            for idx in torch.randperm(len(X)).split(4096):
                d, v = policy.dist(X[idx])
                ratio = (d.log_prob(Ac[idx]).sum(-1) - Lp[idx]).exp()
                clip = torch.clamp(ratio, 0.8, 1.2)
                loss = (-torch.min(ratio * A[idx], clip * A[idx]).mean()
                        + 0.5 * ((v - ret[idx]) ** 2).mean()
                        - 1e-3 * d.entropy().sum(-1).mean())  # fmt: skip
                opt.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(policy.parameters(), 0.5)
                opt.step()
        assert finals is not None
        curve.append((total, time.perf_counter() - t0, float(np.mean(finals))))
        print(f"{curve[-1][1]:6.0f} s {total:9,d} env steps  final J/J(0) (sampled) "
              f"{curve[-1][2]:.3f}", flush=True)  # fmt: skip
    return policy, curve


def metrics(costs: np.ndarray, paths: np.ndarray, dt: float) -> dict[str, float]:
    """costs (T + 1, M) from J(0); paths (M,) mean path length per agent."""
    rel = costs / costs[0]
    hit = rel <= 0.1
    t90 = np.where(hit.any(0), hit.argmax(0) * dt, np.nan)
    return {"final J/J(0)": float(rel[-1].mean()), "final J/J(0) median": float(np.median(rel[-1])),
            "reached 90 %": float(hit.any(0).mean()),
            "time to 90 % (s, median of those)": float(np.nanmedian(t90)) if hit.any() else np.nan,
            "path length": float(paths.mean())}  # fmt: skip


def evaluate_law(law, seed: int, m: int) -> dict[str, float]:
    """A law the batched core steps, on the held-out missions 0 … m − 1 of ``seed``."""
    bs = BatchSim(MissionGenerator(template(law), seed=seed), m, auto_reset=False)
    costs, path = [bs.cost.copy()], np.zeros(m)
    for _ in range(int(bs.steps[0])):
        p = bs.positions.copy()
        bs.step()
        path += np.hypot(*(bs.positions - p).transpose(2, 0, 1)).mean(1)
        costs.append(bs.cost.copy())
    return metrics(np.array(costs), path, template().dt)


def evaluate_alone(law, seed: int, m: int) -> dict[str, float]:
    """Any law (here optimal assignment) on the same held-out missions, each run alone by
    ``Simulator`` for the same number of steps."""
    gen = MissionGenerator(template(law), seed=seed)
    runs, path = [], np.zeros(m)
    for i in range(m):
        sim = Simulator(gen(i))
        st = sim.reset()
        c = []
        for _ in range(sim.steps):
            p = st.positions
            st, info = sim.step(st)
            c.append(info.evaluation.cost)  # J of the pose the step started from
            path[i] += np.hypot(*(st.positions - p).T).mean()
        c.append(sim.evaluate(st).cost)
        runs.append(c)
    costs = np.array(runs).T
    return metrics(costs, path, template().dt)


def evaluate_baselines(seed: int, m: int) -> dict[str, dict[str, float]]:
    """The three laws on the held-out missions 0 … m − 1 of generator seed ``seed``."""
    sw = template().law
    return {"switching law": evaluate_law(sw, seed, m),
            "potential-field law": evaluate_law(sw.potential, seed, m),
            "optimal assignment": evaluate_alone(dfs.make_law("assignment"), seed, m)}  # fmt: skip


def evaluate_policy(policy, seed: int, m: int) -> dict[str, float]:
    """The policy's mean action on the held-out missions."""
    import torch

    from dfswarm.envs import VectorSwarmEnv

    env = VectorSwarmEnv(template(), m, seed=seed, auto_reset=False)
    obs, info = env.reset()
    bs = env.missions.batch
    costs, path = [info["cost"]], np.zeros(m)
    for _ in range(int(bs.steps[0])):
        with torch.no_grad():
            mean = policy.dist(torch.as_tensor(flat(obs)))[0].mean
        p = bs.positions.copy()
        obs, _, _, _, info = env.step((SPEED * torch.tanh(mean)).numpy())
        path += np.hypot(*(bs.positions - p).transpose(2, 0, 1)).mean(1)
        costs.append(info["cost"])
    return metrics(np.array(costs), path, template().dt)


def table(rows: dict[str, dict[str, float]], m: int) -> None:
    """Print the comparison."""
    keys = list(next(iter(rows.values())))
    print(f"{'':22s}" + "".join(f"{k:>36s}" for k in keys))
    for name, r in rows.items():
        print(f"{name:22s}" + "".join(f"{r[k]:36.3f}" for k in keys))
    print(f"(reached 90 %: fraction of the {m} missions)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="training time budget")
    ap.add_argument("--batch", type=int, default=128, help="missions stepped together")
    ap.add_argument("--out", default="vector_ppo.png", help="learning-curve figure")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--missions", type=int, default=100, help="held-out missions")
    ap.add_argument("--baselines-only", action="store_true",
                    help="evaluate the three laws only (no training, no torch)")  # fmt: skip
    args = ap.parse_args()
    held = 10_000 + args.seed  # missions the training never drew
    if args.baselines_only:
        print(f"{args.missions} held-out missions (generator seed {held}):")
        table(evaluate_baselines(held, args.missions), args.missions)
        return
    import torch

    torch.manual_seed(args.seed)
    policy, curve = train(args.minutes, args.batch, args.seed)
    rows = {"PPO (mean action)": evaluate_policy(policy, held, args.missions),
            **evaluate_baselines(held, args.missions)}  # fmt: skip
    print(f"\n{args.missions} held-out missions, after {curve[-1][1]:.0f} s and "
          f"{curve[-1][0]:,} env steps:")  # fmt: skip
    table(rows, args.missions)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.5, 4), dpi=120)
    s, _, c = np.array(curve).T
    ax.plot(s, c, label="PPO, training episodes (sampled actions)")
    for name, style in (
        ("switching law", "k--"),
        ("potential-field law", "g:"),
        ("optimal assignment", "r-."),
    ):
        ax.axhline(rows[name]["final J/J(0)"], ls=style[1:], color=style[0],
                   label=f"{name}, held-out")  # fmt: skip
    ax.plot([s[-1]], [rows["PPO (mean action)"]["final J/J(0)"]], "o", label="PPO, held-out")
    ax.set_xlabel("environment steps")
    ax.set_ylabel("final cost J(T) / J(0)")
    ax.set_ylim(-0.02, 1.1)
    ax.set_title("5 agents, 5 random targets, 50 × 50 cells")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(args.out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
