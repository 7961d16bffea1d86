"""Question: does the on-policy learner's memory h_t remember where its UAV has been?

The hand-written controller's largest lever is a map of where the UAV (and its neighbours) looked;
the learner given that map gains +0.12, with its GRU alone it plateaus. This probe asks whether the
GRU state holds the information such a map is made of. For recurrent policies it rolls out
``--episodes`` episodes (argmax), records at every step t >= 100 of every UAV

* the inputs a probe may read: ``o``, the UAV's o^i now (o_B, unclipped: its position and heading;
  o_T flattened with its mask), ``h_t`` (the memory the UAV carries to t + 1) and both;
* the targets: the UAV's own position k steps ago in its heading frame now (``past_k``, / d_o;
  k = 10, 30, 60, 100), and ``seen``: for the three points 2 d_o ahead, to the left and to the
  right of it, whether it was within d_o of the point in the last 100 steps (1 or 0 each: what a
  map of its own sweeps says about where to turn);

fits the same probes (a ridge regression, and a 2-layer MLP of 64 early-stopped on held-out episodes)
from each input to each target on the ``validation`` stream and reports the R² on episodes of the
``test`` stream. What ``h_t`` adds beyond ``o`` is what the memory remembers; a feed-forward core
(``learner.gru=false``) is the memoryless control.

    python studies/memory_probe/probe.py runs/onpolicy_explore/long250_s0 runs/onpolicy/nogru_s0 \
        --episodes 50 --out docs/results/onpolicy/memory_probe.jsonl
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch
from torch import nn

from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.envs.streams import stream_seed
from uavcomm.evaluation.policy_loading import load_policy

LAGS = (10, 30, 60, 100)
START = 100  # first step with every lag's past position inside the episode


def rollout(spec: str, stream: str, episodes: int) -> dict[str, torch.Tensor]:
    """Per (episode, step, UAV) rows for t >= START: probe inputs and targets, flattened."""
    pol = load_policy(spec)
    env = MultiTargetTrackingEnv(batch_size=(episodes,), **pol.env_overrides())
    env.set_seed(stream_seed(stream, 31))
    act = pol.make_policy(env)
    with torch.no_grad():
        td = env.rollout(env.cfg.max_steps, act, break_when_any_done=False)
    pos = td["state", "uav_pos"]  # [B, T, n, 2], the position before step t's action
    heading = td["state", "uav_heading"]  # [B, T, n]
    h = td["agents", "rnn_state"]  # [B, T, n, H]
    obs = td["agents", "observation"]
    o_t = obs["targets"] * obs["targets_mask"].unsqueeze(-1)  # [B, T, n, K_T, 4], empty slots 0
    o_i = torch.cat([obs["boundary"], o_t.flatten(-2), obs["targets_mask"].float()], -1)  # o^i, flat
    d_o = float(env.cfg.obs_range)
    t = torch.arange(START, pos.shape[1])
    c, s = torch.cos(heading[:, t]), torch.sin(heading[:, t])
    targets = {}
    for k in LAGS:
        rel = pos[:, t - k] - pos[:, t]  # [B, T', n, 2]
        ahead = c * rel[..., 0] + s * rel[..., 1]
        left = -s * rel[..., 0] + c * rel[..., 1]
        targets[f"past_{k}"] = torch.stack([ahead, left], -1) / d_o
    # seen: the points 2 d_o ahead / left / right, within d_o of p_{t-100 .. t-1}
    ahead_dir = torch.stack([c, s], -1)  # [B, T', n, 2]
    left_dir = torch.stack([-s, c], -1)
    points = pos[:, t].unsqueeze(-2) + 2 * d_o * torch.stack([ahead_dir, left_dir, -left_dir], -2)
    past = pos.unfold(1, START, 1)[:, : len(t)]  # [B, T', n, 2, 100]: p_{t-100 .. t-1}
    gap = points.unsqueeze(-1) - past.unsqueeze(-3)  # [B, T', n, 3, 2, 100]
    targets["seen"] = (gap.square().sum(-2) < d_o**2).any(-1).float()  # [B, T', n, 3]
    inputs = {"o": o_i[:, t], "h_t": h[:, t]}
    inputs["o+h_t"] = torch.cat([inputs["o"], inputs["h_t"]], -1)
    # rows grouped by episode (the leading dimension), so a hold-out split can keep episodes whole
    flat = {f"in/{k}": v.reshape(v.shape[0], -1, v.shape[-1]) for k, v in inputs.items()}
    flat.update({f"out/{k}": v.reshape(v.shape[0], -1, v.shape[-1]) for k, v in targets.items()})
    return flat


def ridge_r2(x_fit: torch.Tensor, y_fit: torch.Tensor, x_test: torch.Tensor, y_test: torch.Tensor) -> float:
    """Held-out R² of a linear (ridge, lambda = 1e-3 per row) probe; rows ``[E, R, f]``."""
    xf, yf = x_fit.reshape(-1, x_fit.shape[-1]).double(), y_fit.reshape(-1, y_fit.shape[-1]).double()
    mu, sd = xf.mean(0), xf.std(0).clamp_min(1e-2)
    a = torch.cat([(xf - mu) / sd, torch.ones(len(xf), 1, dtype=xf.dtype)], 1)
    w = torch.linalg.solve(a.T @ a + 1e-3 * len(a) * torch.eye(a.shape[1], dtype=a.dtype), a.T @ yf)
    xt, yt = x_test.reshape(-1, x_test.shape[-1]).double(), y_test.reshape(-1, y_test.shape[-1]).double()
    pred = torch.cat([(xt - mu) / sd, torch.ones(len(xt), 1, dtype=xt.dtype)], 1) @ w
    return float(1 - (pred - yt).square().sum() / (yt - yt.mean(0)).square().sum())


def fit_r2(x_fit: torch.Tensor, y_fit: torch.Tensor, x_test: torch.Tensor, y_test: torch.Tensor) -> float:
    """Held-out R² (pooled over the target's components) of a 2-layer MLP probe; rows ``[E, R, f]``,
    early-stopped on a tenth of the fitting episodes (whole episodes held out)."""
    episodes, per_episode = x_fit.shape[0], x_fit.shape[1]
    split = (episodes - max(1, episodes // 10)) * per_episode  # the last episodes are held out
    x_test, y_test = x_test.reshape(-1, x_test.shape[-1]), y_test.reshape(-1, y_test.shape[-1])
    x_fit, y_fit = x_fit.reshape(-1, x_fit.shape[-1]), y_fit.reshape(-1, y_fit.shape[-1])
    mu, sd = x_fit.mean(0), x_fit.std(0).clamp_min(1e-2)  # dead units: no blow-up on test rows
    ym, ys = y_fit.mean(0), y_fit.std(0).clamp_min(1e-6)
    xf, yf = (x_fit - mu) / sd, (y_fit - ym) / ys
    train, hold = torch.arange(split), torch.arange(split, len(xf))
    torch.manual_seed(0)
    net = nn.Sequential(
        nn.Linear(xf.shape[1], 64), nn.ReLU(), nn.Linear(64, 64), nn.ReLU(), nn.Linear(64, yf.shape[1])
    )
    opt = torch.optim.Adam(net.parameters(), lr=3e-3)
    best, best_state, worse = float("inf"), None, 0
    for _ in range(300):
        opt.zero_grad()
        loss = (net(xf[train]) - yf[train]).square().mean()
        loss.backward()
        opt.step()
        with torch.no_grad():
            val = (net(xf[hold]) - yf[hold]).square().mean().item()
        if val < best - 1e-5:
            best, best_state, worse = val, {k: v.clone() for k, v in net.state_dict().items()}, 0
        else:
            worse += 1
            if worse >= 20:
                break
    net.load_state_dict(best_state)
    with torch.no_grad():
        pred = net((x_test - mu) / sd) * ys + ym
    resid = (pred - y_test).square().sum()
    total = (y_test - y_test.mean(0)).square().sum()
    return float(1 - resid / total)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("specs", nargs="+")
    p.add_argument("--episodes", type=int, default=50)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--out", default="docs/results/onpolicy/memory_probe.jsonl")
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for spec in a.specs:
        fit, test = rollout(spec, "validation", a.episodes), rollout(spec, "test", a.episodes)
        line: dict = {"spec": spec, "episodes": a.episodes}
        for y in (k for k in fit if k.startswith("out/")):
            for x in (k for k in fit if k.startswith("in/")):
                line[f"{y[4:]}|{x[3:]}|linear"] = round(ridge_r2(fit[x], fit[y], test[x], test[y]), 3)
                line[f"{y[4:]}|{x[3:]}|mlp"] = round(fit_r2(fit[x], fit[y], test[x], test[y]), 3)
        print(json.dumps(line), flush=True)
        with out.open("a") as f:
            f.write(json.dumps(line) + "\n")


if __name__ == "__main__":
    main()
