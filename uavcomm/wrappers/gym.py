"""The Gymnasium front door: one swarm as a ``gymnasium.Env``, the env batch as a ``VectorEnv``.

Both are thin adapters over :class:`uavcomm.envs.MultiTargetTrackingEnv` (the same simulator, the
same seeds): no second world model.  ``import uavcomm.wrappers`` registers
``"uavcomm/MultiTargetTracking-v0"``::

    import gymnasium, uavcomm.wrappers
    env = gymnasium.make("uavcomm/MultiTargetTracking-v0", scenario="t3_1km_5")
    obs, info = env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

Keyword arguments: ``scenario`` (a ``uavcomm/conf/env`` name such as ``"paper"``, ``"t3_2km_20"``;
None = the paper's Table 1 world), ``seed``, ``device`` and any field of
:class:`uavcomm.envs.TrackingConfig` (``n_uavs=5``, ``max_steps=50``, ...).  ``msg_dim`` defaults
to 0 here (no messages: the action is one ``MultiDiscrete``); with ``msg_dim=d > 0`` the action
also carries each UAV's message and the observation the messages sent at the previous step.

Observation (``spaces.Dict``; n UAVs, K_T = min(max_obs_targets, n_targets) target slots,
K = 1 + min(max_neighbours, n - 1) neighbour slots, slot 0 the UAV itself; see
:mod:`uavcomm.keys`):

* ``boundary``        ``Box(-1, 1, (n, 6))``: distances to the W, E, S, N edges / boundary range
  (clipped to 1), cos and sin of the heading;
* ``targets``         ``Box(-high, high, (n, K_T, 4))``: the observed targets in the UAV's heading
  frame (relative position / d_o, within ±1; relative velocity / v_U, within ±(1 + v_T / v_U);
  ``high`` adds 1e-4 of float slack), zeros where padded (slot order: :data:`uavcomm.keys.OBS_TARGETS`);
* ``targets_mask``    ``MultiBinary((n, K_T))``: 1 for a real target slot;
* ``neighbours``      ``Box(0, n - 1, (n, K), int64)``: UAV indices of the single-hop neighbours
  within d_c, in the slot order of the targets (padded with the UAV's own index);
* ``neighbours_mask`` ``MultiBinary((n, K))`` and ``received_mask`` ``MultiBinary((n, K))`` (the
  links whose message arrived this step; equal without message loss);
* ``messages``        ``Box(-1, 1, (n, d))`` (``msg_dim > 0`` only): the message each UAV sent at
  the previous step (zeros after reset); UAV i receives ``messages[neighbours[i]]`` where
  ``received_mask[i]``; ``received_messages`` ``Box(-inf, inf, (n, K, d))`` with
  ``materialize_received=True`` (message errors).

Action: ``MultiDiscrete([n_actions] * n)``, UAV i's heading-rate level (Eq. 5); with messages
``Dict(action=MultiDiscrete([n_actions] * n), message=Box(-1, 1, (n, d)))``.  Reward: the mean over
the UAVs of Eq. 9 (the paper's average reward, Eq. 27); ``info["agent_rewards"]`` holds the n
rewards, ``info`` also the step's ``avg_target``, ``collective_target`` and ``coverage``.  Episodes
never terminate; they are truncated after ``max_steps`` steps.  ``reset(seed=s)`` reseeds the world:
the same seed and actions give the same numbers.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.wrappers import _core

__all__ = ["MultiTargetTrackingGymEnv", "MultiTargetTrackingVectorEnv", "action_space", "observation_space"]


def observation_space(env: MultiTargetTrackingEnv) -> spaces.Dict:
    """The ``Dict`` observation space of one swarm of ``env``."""
    n, kt, k, d = env.n, env.n_obs, env.n_slots, env.cfg.msg_dim
    inf = np.inf
    high = np.broadcast_to(_core.target_feature_bound(env), (n, kt, 4))
    sp: dict[str, spaces.Space] = {
        "boundary": spaces.Box(-1.0, 1.0, (n, 6), np.float32),
        "targets": spaces.Box(-high, high, (n, kt, 4), np.float32),
        "targets_mask": spaces.MultiBinary((n, kt)),
        "neighbours": spaces.Box(0, n - 1, (n, k), np.int64),
        "neighbours_mask": spaces.MultiBinary((n, k)),
        "received_mask": spaces.MultiBinary((n, k)),
    }
    if d > 0:
        sp["messages"] = spaces.Box(_core.MESSAGE_LOW, _core.MESSAGE_HIGH, (n, d), np.float32)
        if env.cfg.materialize_received:
            sp["received_messages"] = spaces.Box(-inf, inf, (n, k, d), np.float32)
    return spaces.Dict(sp)


def action_space(env: MultiTargetTrackingEnv) -> spaces.Space:
    """``MultiDiscrete([n_actions] * n)``, with messages ``Dict(action=..., message=Box(-1, 1, (n, d)))``."""
    heading = spaces.MultiDiscrete(np.full(env.n, env.cfg.n_actions, dtype=np.int64))
    if env.cfg.msg_dim == 0:
        return heading
    message = spaces.Box(_core.MESSAGE_LOW, _core.MESSAGE_HIGH, (env.n, env.cfg.msg_dim), np.float32)
    return spaces.Dict({"action": heading, "message": message})


def _parse(env: MultiTargetTrackingEnv, action: Any, batch: tuple[int, ...]):
    """(heading actions, messages or None) of a Gymnasium action, checked."""
    shape = (*batch, env.n)
    if env.cfg.msg_dim == 0:
        if isinstance(action, dict):
            raise ValueError(
                "this env has no messages (msg_dim=0): the action is one array of heading levels"
            )
        return _core.check_actions(action, env.cfg.n_actions, shape), None
    if not isinstance(action, dict) or set(action) != {"action", "message"}:
        got = sorted(action) if isinstance(action, dict) else type(action).__name__
        raise ValueError(
            f"with msg_dim={env.cfg.msg_dim} the action is a dict with keys ['action', 'message'], got {got}"
        )
    a = _core.check_actions(action["action"], env.cfg.n_actions, shape, field="action['action']")
    m = _core.check_messages(action["message"], (*shape, env.cfg.msg_dim), field="action['message']")
    return a, m


class MultiTargetTrackingGymEnv(gymnasium.Env):
    """One swarm of :class:`~uavcomm.envs.MultiTargetTrackingEnv` as a ``gymnasium.Env`` (module doc).

    ``self.env`` is the underlying TorchRL env (batch size ``()``).
    """

    metadata = {"render_modes": []}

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
        self.env = _core.make_env(scenario, env_kwargs, (), seed, device, default_msg_dim=0)
        self.observation_space = observation_space(self.env)
        self.action_space = action_space(self.env)
        self.render_mode = None
        self._started = False

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self.env.set_seed(int(seed))
        td = self.env.reset()
        self._started = True
        return _core.swarm_arrays(td, self.env), self._info(td)

    def step(self, action: Any):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        a, m = _parse(self.env, action, ())
        nxt = self.env.step(_core.action_td(self.env, a, m)).get("next")
        rewards = nxt.get(K.REWARD).squeeze(-1).detach().cpu().numpy()
        truncated = bool(nxt.get("truncated").item())
        return (
            _core.swarm_arrays(nxt, self.env),
            float(rewards.mean()),
            False,
            truncated,
            self._info(nxt, rewards),
        )

    def _info(self, td, rewards: np.ndarray | None = None) -> dict[str, Any]:
        info: dict[str, Any] = {k: float(v) for k, v in _core.metrics(td).items()}
        if rewards is None:
            info.pop("avg_reward")  # no reward at reset
        else:
            info["agent_rewards"] = rewards
        return info


class MultiTargetTrackingVectorEnv(VectorEnv):
    """The env batch (``num_envs`` swarms stepped as one tensor program) as a ``gymnasium.vector.VectorEnv``.

    Spaces are the single-swarm ones of :class:`MultiTargetTrackingGymEnv` (``single_*``), batched
    along a leading ``num_envs`` axis.  All swarms run in lockstep (same ``max_steps``, never
    terminated), so they truncate together; autoreset is ``NEXT_STEP``: the step after a truncation
    resets every swarm (the actions are ignored) and returns reward 0 (``agent_rewards`` zeros).
    ``reset(seed=s)`` takes one int (the swarms share the world's generators).  ``infos`` holds the
    per-swarm metrics and ``agent_rewards`` ``[num_envs, n]`` (each with its ``_<key>`` mask).
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        scenario: str | None = None,
        *,
        seed: int | None = None,
        device: str = "cpu",
        render_mode: str | None = None,
        **env_kwargs: Any,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        _core.check_render_mode(render_mode)
        self.env = _core.make_env(scenario, env_kwargs, (num_envs,), seed, device, default_msg_dim=0)
        self.num_envs = num_envs
        self.render_mode = None
        self.single_observation_space = observation_space(self.env)
        self.single_action_space = action_space(self.env)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._needs_reset = True
        self._started = False

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        if isinstance(seed, (list, tuple)):
            raise ValueError(
                "seed must be one int or None: the swarms of the batch share the world's generators, "
                f"got a list of {len(seed)} seeds"
            )
        super().reset(seed=seed)
        if seed is not None:
            self.env.set_seed(int(seed))
        td = self.env.reset()
        self._started, self._needs_reset = True, False
        return _core.swarm_arrays(td, self.env), self._infos(td)

    def step(self, actions: Any):
        if not self._started:
            raise RuntimeError("call reset() before step()")
        b = self.num_envs
        a, m = _parse(self.env, actions, (b,))
        if self._needs_reset:  # NEXT_STEP autoreset: every swarm truncated together at the last step
            td = self.env.reset()
            self._needs_reset = False
            zeros = np.zeros(b, dtype=bool)
            infos = self._infos(td, np.zeros((b, self.env.n), dtype=np.float32))
            return _core.swarm_arrays(td, self.env), np.zeros(b), zeros, zeros.copy(), infos
        nxt = self.env.step(_core.action_td(self.env, a, m)).get("next")
        rewards = nxt.get(K.REWARD).squeeze(-1).detach().cpu().numpy()  # [B, n]
        truncated = nxt.get("truncated").reshape(b).detach().cpu().numpy().astype(bool)
        self._needs_reset = bool(truncated.any())
        terminated = np.zeros(b, dtype=bool)
        obs = _core.swarm_arrays(nxt, self.env)
        return obs, rewards.mean(-1).astype(np.float64), terminated, truncated, self._infos(nxt, rewards)

    def _infos(self, td, rewards: np.ndarray | None = None) -> dict[str, Any]:
        infos: dict[str, Any] = dict(_core.metrics(td))
        if rewards is None:
            infos.pop("avg_reward")
        else:
            infos["agent_rewards"] = rewards
            infos["avg_reward"] = rewards.mean(-1)
        for key in list(infos):
            infos["_" + key] = np.ones(self.num_envs, dtype=bool)
        return infos
