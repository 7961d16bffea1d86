"""Shared helpers of the environment test suite (``tests/test_env_*.py``).

Everything is exposed through the session-scoped ``ref`` fixture (a namespace
of plain functions), so the test modules never import this file directly:

* ``ref.make_env(**kw)``          a small deterministic env (msg_dim 0, no target turning).
* ``ref.set_state(env, ...)``     overwrite ``env._state`` with hand-chosen positions.
* ``ref.random_state(env, rng)``  uniform random state, redrawn until no distance sits on a threshold.
* ``ref.observe(env)``            observation, reward and metrics of the current state.
* ``ref.step(env, a, msg)``       ``env.step`` with an action; returns the ``"next"`` TensorDict.
* ``ref.brute(cfg, ...)``         O(n·m + n²) float64 python reference of 4.1-4.2 / Eq. 6-9, 27-30;
  ``ref.brute_env(env)`` applies it to every env of the batch.
* ``ref.state_of(td, env)``       the per-env numpy state carried under ``"state"`` in a TensorDict.
"""

from __future__ import annotations

import math
import os
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv

if os.environ.get("PYTEST_XDIST_WORKER"):
    # `pytest -n 2` (the README's test command): two workers share the machine's cores, so each
    # keeps to one torch thread. In-process training calls torch.set_num_threads(cfg.threads);
    # with two threads per worker the workers' OpenMP pools contend, and a 4-second test takes 70.
    _set_num_threads = torch.set_num_threads
    torch.set_num_threads = lambda n: _set_num_threads(1)
    _set_num_threads(1)

#: distance band around a threshold inside which float32 and float64 may disagree.
AMBIGUITY = 1e-3


def make_env(seed: int = 0, **kw) -> MultiTargetTrackingEnv:
    """Env with deterministic targets and no messages unless overridden."""
    kw.setdefault("msg_dim", 0)
    kw.setdefault("target_max_turn_rate", 0.0)
    batch_size = kw.pop("batch_size", ())
    return MultiTargetTrackingEnv(batch_size=batch_size, seed=seed, **kw)


def _soa(xy, bf: int) -> torch.Tensor:
    """``[n, 2]`` or ``[Bf, n, 2]`` → ``[Bf, 2, n]`` float32."""
    t = torch.as_tensor(np.asarray(xy, dtype=np.float64), dtype=torch.float32)
    if t.dim() == 2:
        t = t.unsqueeze(0).expand(bf, *t.shape)
    assert t.shape[0] == bf and t.shape[-1] == 2, t.shape
    return t.transpose(1, 2).contiguous()


def _per_env(x, bf: int) -> torch.Tensor:
    t = torch.as_tensor(np.asarray(x, dtype=np.float64), dtype=torch.float32)
    if t.dim() == 1:
        t = t.unsqueeze(0).expand(bf, t.shape[0])
    assert t.shape[0] == bf, t.shape
    return t.contiguous()


def set_state(env, uav_xy=None, uav_heading=None, target_xy=None, target_heading=None, messages=None):
    """Reset if needed, then overwrite the chosen parts of ``env._state``.

    Positions are ``[n, 2]`` (same for every env) or ``[Bf, n, 2]``; headings
    ``[n]`` or ``[Bf, n]``.
    """
    if env._state is None:
        env.reset()
    bf = env._bf
    s = dict(env._state)
    if uav_xy is not None:
        s["uav_pos"] = _soa(uav_xy, bf)
    if uav_heading is not None:
        s["uav_heading"] = _per_env(uav_heading, bf)
    if target_xy is not None:
        s["target_pos"] = _soa(target_xy, bf)
    if target_heading is not None:
        s["target_heading"] = _per_env(target_heading, bf)
    if messages is not None:
        s["messages"] = torch.as_tensor(messages, dtype=torch.float32).reshape(bf, env.n, env.cfg.msg_dim)
    assert s["uav_pos"].shape == (bf, 2, env.n)
    assert s["uav_heading"].shape == (bf, env.n)
    assert s["target_pos"].shape == (bf, 2, env.m)
    assert s["target_heading"].shape == (bf, env.m)
    env._state = s
    return env


def observe(env):
    """Observation, reward and metrics of the current ``env._state``."""
    return env._observe(reward=True)


def action_td(env, action, message=None) -> TensorDict:
    td = TensorDict({}, batch_size=env.batch_size)
    a = torch.as_tensor(action)
    if tuple(a.shape) == (env.n,) and len(env.batch_size) > 0:
        a = a.expand(*env.batch_size, env.n).clone()  # same action row in every env
    td.set(K.ACTION, a)
    d = env.cfg.msg_dim
    if message is None and d > 0:
        message = torch.zeros(*env.batch_size, env.n, d)
    if message is not None:
        td.set(K.MESSAGE, torch.as_tensor(message, dtype=torch.float32))
    return td


def step(env, action, message=None):
    """``env.step`` with an action; returns the ``"next"`` TensorDict."""
    return env.step(action_td(env, action, message))["next"]


def flat(td_value: torch.Tensor, env) -> torch.Tensor:
    """``[*B, ...]`` → ``[Bf, ...]``."""
    return td_value.reshape(env._bf, *td_value.shape[len(env.batch_size) :])


def state_of(td, env) -> list[dict]:
    """Per-env float64 numpy state from a TensorDict's ``"state"`` entry."""
    out = []
    up, uh = flat(td[K.UAV_POS], env), flat(td[K.UAV_HEADING], env)
    tp, th = flat(td[K.TARGET_POS], env), flat(td[K.TARGET_HEADING], env)
    for b in range(env._bf):
        out.append(
            {
                "uav_xy": up[b].double().numpy(),
                "uav_h": uh[b].double().numpy(),
                "tgt_xy": tp[b].double().numpy(),
                "tgt_h": th[b].double().numpy(),
            }
        )
    return out


def internal_state(env) -> list[dict]:
    """Per-env float64 numpy state from ``env._state``."""
    s = env._state
    return [
        {
            "uav_xy": s["uav_pos"][b].T.double().numpy(),
            "uav_h": s["uav_heading"][b].double().numpy(),
            "tgt_xy": s["target_pos"][b].T.double().numpy(),
            "tgt_h": s["target_heading"][b].double().numpy(),
        }
        for b in range(env._bf)
    ]


def brute(cfg, uav_xy, uav_h, tgt_xy, tgt_h) -> SimpleNamespace:
    """Python-loop reference of one env: rewards (Eq. 6-9), graph, observation, metrics (Eq. 27-30).

    Also reports ``ambiguous``: True when some distance lies within
    ``AMBIGUITY`` of a threshold (d_o, 2 d_o, d_c) or an edge distance within
    it of d_o, where float32 and float64 may classify differently.
    """
    uav_xy, tgt_xy = np.asarray(uav_xy, np.float64), np.asarray(tgt_xy, np.float64)
    n, m = len(uav_xy), len(tgt_xy)
    r_o, d_c, L = cfg.obs_range, cfg.comm_range, cfg.map_size
    v_u, v_t = cfg.uav_speed, cfg.target_speed
    ambiguous = False
    r_tar, r_rt, r_bound = np.zeros(n), np.zeros(n), np.zeros(n)
    n_tracked = np.zeros(n, dtype=np.int64)
    tracked, neighbours, features = [], [], []
    d_ut = np.zeros((n, m))
    d_uu = np.zeros((n, n))
    seen = np.zeros(m, dtype=bool)
    for i in range(n):
        xi, yi = uav_xy[i]
        c, s = math.cos(uav_h[i]), math.sin(uav_h[i])
        tr, feats = [], []
        for k in range(m):
            dx, dy = tgt_xy[k, 0] - xi, tgt_xy[k, 1] - yi
            d = math.hypot(dx, dy)
            d_ut[i, k] = d
            ambiguous |= abs(d - r_o) < AMBIGUITY
            if d <= r_o:
                r_tar[i] += 1.0 + (r_o - d) / r_o
                n_tracked[i] += 1
                seen[k] = True
                tr.append(k)
                rvx = v_t * math.cos(tgt_h[k]) - v_u * c
                rvy = v_t * math.sin(tgt_h[k]) - v_u * s
                feats.append(
                    (
                        d,
                        k,
                        [
                            (c * dx + s * dy) / r_o,
                            (c * dy - s * dx) / r_o,
                            (c * rvx + s * rvy) / v_u,
                            (c * rvy - s * rvx) / v_u,
                        ],
                    )
                )
        tracked.append(set(tr))
        features.append(sorted(feats, key=lambda f: f[0]))
        nb = []
        for j in range(n):
            d = math.hypot(uav_xy[j, 0] - xi, uav_xy[j, 1] - yi)
            d_uu[i, j] = d
            if j == i:
                continue
            ambiguous |= abs(d - 2 * r_o) < AMBIGUITY or abs(d - d_c) < AMBIGUITY
            if d <= 2 * r_o:
                r_rt[i] += -0.5 * math.exp((2 * r_o - d) / (2 * r_o))
            if d <= d_c:
                nb.append(j)
        neighbours.append(set(nb))
        d_bound = min(xi, L - xi, yi, L - yi)
        ambiguous |= abs(d_bound - r_o) < AMBIGUITY
        if d_bound < r_o:
            r_bound[i] = -0.5 * (r_o - d_bound) / r_o
    reward = r_tar + r_rt + r_bound
    collective = int(seen.sum())
    return SimpleNamespace(
        r_tar=r_tar,
        r_rt=r_rt,
        r_bound=r_bound,
        reward=reward,
        n_tracked=n_tracked,
        tracked=tracked,
        neighbours=neighbours,
        features=features,
        d_ut=d_ut,
        d_uu=d_uu,
        ambiguous=ambiguous,
        avg_reward=float(reward.mean()),
        avg_target=float(n_tracked.mean()),
        collective_target=collective,
        coverage=collective / m,
    )


def brute_env(env) -> list[SimpleNamespace]:
    """Reference for every env of the batch, from ``env._state``."""
    return [brute(env.cfg, **s) for s in internal_state(env)]


def random_state(
    env,
    rng: np.random.Generator,
    lo: float = 0.0,
    hi: float | None = None,
    tries: int = 50,
    check: bool = True,
):
    """Uniform positions in ``[lo, hi]²`` and uniform headings for every env of the batch.

    Redraws (up to ``tries`` times) while some distance of the reference is
    ambiguous (within ``AMBIGUITY`` of a threshold), so that float32 and the
    float64 reference must agree exactly on every set.  ``check=False`` skips
    the reference (env-vs-env comparisons).
    """
    hi = env.cfg.map_size if hi is None else hi
    bf = env._bf
    for _ in range(tries):
        set_state(
            env,
            uav_xy=rng.uniform(lo, hi, size=(bf, env.n, 2)),
            uav_heading=rng.uniform(-math.pi, math.pi, size=(bf, env.n)),
            target_xy=rng.uniform(lo, hi, size=(bf, env.m, 2)),
            target_heading=rng.uniform(-math.pi, math.pi, size=(bf, env.m)),
        )
        if not check or not any(r.ambiguous for r in brute_env(env)):
            return env
    raise AssertionError("could not draw an unambiguous random state")


def valid_set(index_row: torch.Tensor, mask_row: torch.Tensor) -> set[int]:
    return {int(j) for j in index_row[mask_row]}


@pytest.fixture(scope="session")
def ref() -> SimpleNamespace:
    return SimpleNamespace(
        AMBIGUITY=AMBIGUITY,
        make_env=make_env,
        set_state=set_state,
        observe=observe,
        action_td=action_td,
        step=step,
        flat=flat,
        state_of=state_of,
        internal_state=internal_state,
        brute=brute,
        brute_env=brute_env,
        random_state=random_state,
        valid_set=valid_set,
    )
