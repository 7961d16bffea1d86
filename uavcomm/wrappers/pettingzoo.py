"""The PettingZoo front door: a ``ParallelEnv`` with one agent per UAV.

A thin adapter over one swarm of :class:`uavcomm.envs.MultiTargetTrackingEnv` (the same simulator
and seeds)::

    from uavcomm.wrappers.pettingzoo import parallel_env
    env = parallel_env(scenario="t3_1km_5", msg_dim=8)
    obs, infos = env.reset(seed=0)
    obs, rewards, terminations, truncations, infos = env.step(
        {a: env.action_space(a).sample() for a in env.agents})

Keyword arguments as for the Gymnasium env (``scenario``, ``seed``, ``device`` and any
:class:`uavcomm.envs.TrackingConfig` field), but ``msg_dim`` keeps the paper's default (100):
messages are part of every agent's action and observation when ``msg_dim > 0``.

Agents ``"uav_0" .. "uav_{n-1}"``.  Observation of agent i (``spaces.Dict``; K_T target slots,
K neighbour slots, slot 0 the agent itself):

* ``boundary``        ``Box(-1, 1, (6,))``, ``targets`` ``Box(-high, high, (K_T, 4))``,
  ``targets_mask`` ``MultiBinary(K_T)``: the agent's own observation (as in the Gymnasium env);
* ``neighbours``      ``Box(0, n - 1, (K,), int64)``, ``neighbours_mask`` ``MultiBinary(K)``,
  ``received_mask`` ``MultiBinary(K)``: its single-hop neighbours (UAV indices, slot order of
  :data:`uavcomm.keys.OBS_TARGETS`) and the links whose message arrived;
* ``messages``        ``Box(-1, 1, (K, d))`` (``msg_dim > 0``): the messages it received this step,
  in neighbour-slot order (slot 0 its own previous message), zeros where ``received_mask`` is 0
  (``Box(-inf, inf)`` with message errors, ``msg_error_prob > 0``, which replace a message by noise).

Action of agent i: ``Discrete(n_actions)`` (its heading-rate level, Eq. 5); with messages
``Dict(action=Discrete(n_actions), message=Box(-1, 1, (d,)))``, the message broadcast to its
neighbours (received at the next step).  Reward: agent i's Eq. 9; ``infos[agent]`` holds its reward
terms and ``n_tracked``.  No agent terminates; all are truncated after ``max_steps`` steps, and then
``agents`` is empty.  ``state()`` is the world: UAV positions (x, y) and headings, then the
targets', flattened.  ``reset(seed=s)`` reseeds: the same seed and actions give the same numbers.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from uavcomm import keys as K
from uavcomm.wrappers import _core

__all__ = ["MultiTargetTrackingParallelEnv", "parallel_env"]


def parallel_env(scenario: str | None = None, **kwargs: Any) -> MultiTargetTrackingParallelEnv:
    """A :class:`MultiTargetTrackingParallelEnv` (PettingZoo's ``parallel_env`` convention)."""
    return MultiTargetTrackingParallelEnv(scenario, **kwargs)


class MultiTargetTrackingParallelEnv(ParallelEnv):
    """One swarm as a PettingZoo ``ParallelEnv`` (module doc); ``self.env`` is the TorchRL env."""

    metadata = {"name": "uavcomm_multi_target_tracking_v0", "render_modes": [], "is_parallelizable": True}

    def __init__(
        self,
        scenario: str | None = None,
        *,
        seed: int | None = None,
        device: str = "cpu",
        render_mode: str | None = None,
        **env_kwargs: Any,
    ) -> None:
        _core.check_render_mode(render_mode)
        self.env = _core.make_env(scenario, env_kwargs, (), seed, device)
        e = self.env
        self.render_mode = None
        self.possible_agents = [f"uav_{i}" for i in range(e.n)]
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        d, kt, k = e.cfg.msg_dim, e.n_obs, e.n_slots
        sp: dict[str, spaces.Space] = {
            "boundary": spaces.Box(-1.0, 1.0, (6,), np.float32),
            "targets": spaces.Box(
                -np.broadcast_to(_core.target_feature_bound(e), (kt, 4)),
                np.broadcast_to(_core.target_feature_bound(e), (kt, 4)),
                (kt, 4),
                np.float32,
            ),
            "targets_mask": spaces.MultiBinary(kt),
            "neighbours": spaces.Box(0, e.n - 1, (k,), np.int64),
            "neighbours_mask": spaces.MultiBinary(k),
            "received_mask": spaces.MultiBinary(k),
        }
        if d > 0:
            noisy = e.cfg.materialize_received or e.cfg.msg_error_prob > 0
            lo, hi = (-np.inf, np.inf) if noisy else (_core.MESSAGE_LOW, _core.MESSAGE_HIGH)
            sp["messages"] = spaces.Box(lo, hi, (k, d), np.float32)
        self._obs_space = spaces.Dict(sp)
        heading = spaces.Discrete(e.cfg.n_actions)
        if d == 0:
            self._act_space: spaces.Space = heading
        else:
            msg = spaces.Box(_core.MESSAGE_LOW, _core.MESSAGE_HIGH, (d,), np.float32)
            self._act_space = spaces.Dict({"action": heading, "message": msg})
        self.state_space = spaces.Box(-np.inf, np.inf, (3 * (e.n + e.m),), np.float32)
        self._td = None

    def observation_space(self, agent: str) -> spaces.Space:
        """The same space object at every call (PettingZoo's requirement: seeding works on it)."""
        self._check_agent(agent)
        return self._obs_space

    def action_space(self, agent: str) -> spaces.Space:
        self._check_agent(agent)
        return self._act_space

    def _check_agent(self, agent: str) -> None:
        if agent not in self._index:
            raise KeyError(
                f"unknown agent {agent!r}; agents are uav_0 .. uav_{len(self.possible_agents) - 1}"
            )

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.env.set_seed(int(seed))
        self._td = self.env.reset()
        self.agents = list(self.possible_agents)
        obs = self._observations(self._td)
        return obs, {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]):
        if self._td is None:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            raise RuntimeError("the episode is over (every agent is truncated): call reset()")
        if not isinstance(actions, dict):
            raise ValueError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
        missing, unknown = set(self.agents) - set(actions), set(actions) - set(self.agents)
        if missing or unknown:
            raise ValueError(
                "actions must hold one action per live agent: "
                f"missing {sorted(missing)}, unknown {sorted(unknown)}"
            )
        e = self.env
        d = e.cfg.msg_dim
        heading = np.empty(e.n, dtype=np.int64)
        message = np.zeros((e.n, d), dtype=np.float32) if d > 0 else None
        for agent, act in actions.items():
            i = self._index[agent]
            if d > 0:
                if not isinstance(act, dict) or set(act) != {"action", "message"}:
                    got = sorted(act) if isinstance(act, dict) else type(act).__name__
                    raise ValueError(
                        f"the action of {agent} is a dict with keys ['action', 'message'] "
                        f"(msg_dim={d}), got {got}"
                    )
                a, m = act["action"], act["message"]
                message[i] = _core.check_messages(m, (d,), field=f"the message of {agent}")
            else:
                a = act
            heading[i] = _core.check_actions(a, e.cfg.n_actions, (), field=f"the action of {agent}")
        nxt = e.step(_core.action_td(e, heading, message)).get("next")
        self._td = nxt
        obs = self._observations(nxt)
        rew = nxt.get(K.REWARD).squeeze(-1).detach().cpu().numpy()
        info = {
            key[-1]: nxt.get(key).squeeze(-1).detach().cpu().numpy()
            for key in (K.TRACKING_REWARD, K.REPEATED_PENALTY, K.BOUNDARY_PENALTY, K.N_TRACKED)
        }
        truncated = bool(nxt.get("truncated").item())
        agents = self.agents
        rewards = {a: float(rew[self._index[a]]) for a in agents}
        infos = {a: {k: float(v[self._index[a]]) for k, v in info.items()} for a in agents}
        terminations = dict.fromkeys(agents, False)
        truncations = dict.fromkeys(agents, truncated)
        if truncated:
            self.agents = []
        return {a: obs[a] for a in agents}, rewards, terminations, truncations, infos

    def _observations(self, td) -> dict[str, dict[str, np.ndarray]]:
        e = self.env
        arrays = _core.swarm_arrays(td, e)
        if e.cfg.msg_dim > 0:
            if e.cfg.materialize_received:
                received = arrays.pop("received_messages")
            else:
                received = arrays["messages"][arrays["neighbours"]]  # [n, K, d]
            arrays["messages"] = received * arrays["received_mask"][..., None].astype(np.float32)
        return {a: {k: v[i] for k, v in arrays.items()} for i, a in enumerate(self.possible_agents)}

    def state(self) -> np.ndarray:
        if self._td is None:
            raise RuntimeError("call reset() before state()")
        td = self._td
        parts = [
            td.get(K.UAV_POS),
            td.get(K.UAV_HEADING).unsqueeze(-1),
            td.get(K.TARGET_POS),
            td.get(K.TARGET_HEADING).unsqueeze(-1),
        ]
        return np.concatenate([p.detach().cpu().numpy().reshape(-1) for p in parts]).astype(np.float32)

    def close(self) -> None:
        pass
