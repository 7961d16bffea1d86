"""The multi-target-tracking world of section 4, as a batched TorchRL ``EnvBase``.

This class steps the whole world (VMAS-style): kinematics (Eq. 4–5), target
observation (4.1.2), reward (Eq. 6–9), the single-hop neighbour graph (4.2),
the message channel (5.1, failures 6.5) and the metrics (Eq. 27–30).  Its plain
formulas live in :mod:`uavcomm.envs.dynamics` (Eq. 4–5, 7–8), its specs and action
checks in :mod:`uavcomm.envs.specs`, the channel in :mod:`uavcomm.envs.channel`.  A batch
of ``B`` independent swarms is stepped as one tensor program: there is no
Python loop over environments, agents or targets.

Step order (one call to ``step``), all envs at once:

1. heading rate from the action through Eq. 5;
2. UAV position advanced with the *current* heading, then the heading with
   the rate (Eq. 4), positions kept in ``[0, L]²`` (clamp, or reflect);
3. targets turn by a uniform random rate in ``[-max, max]`` and advance,
   reflecting at the edges;
4. observation, reward and metrics are computed on the new state; the
   messages sent with this action become the next observation's messages
   (``msg_delay`` k steps later with a delay: :class:`~uavcomm.envs.channel.DelayLine`).

The environment is stateful (the world lives on ``self``), like VMAS; the
TensorDicts it returns carry the full state under ``"state"``.
"""

from __future__ import annotations

import math
from dataclasses import asdict

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from uavcomm import keys as K
from uavcomm.envs.channel import DelayLine, MessageChannel
from uavcomm.envs.config import TrackingConfig
from uavcomm.envs.dynamics import boundary_penalty, heading_rates, keep_in_area, repeated_penalty, wrap_angle
from uavcomm.envs.geometry import Candidates, CellGrid, indicator, near_candidates, select_within
from uavcomm.envs.metrics import swarm_metrics, target_watchers
from uavcomm.envs.search import CompiledSearchFeatures, SearchGrid, observe_search, search_features
from uavcomm.envs.specs import check_action, make_specs, nested_dict
from uavcomm.envs.views import peer_view, target_view

#: dense search is used below this many UAV–point pairs per env (``auto``).
DENSE_PAIR_LIMIT = 4096


class MultiTargetTrackingEnv(EnvBase):
    """n fixed-wing UAVs tracking m moving ground targets (paper section 4).

    ``MultiTargetTrackingEnv()`` is the paper's training scenario (Table 1).

    Args:
        cfg: a :class:`TrackingConfig`; keyword ``overrides`` replace fields.
        batch_size: the env batch ``*B`` (``()``, ``(B,)``, ``(B1, B2)``...).
        device: torch device of every tensor.
        seed: seed of the world and channel generators (``set_seed`` reseeds).

    Keys and shapes are documented in :mod:`uavcomm.keys` and the README.
    """

    batch_locked = True

    def __init__(
        self,
        cfg: TrackingConfig | None = None,
        *,
        batch_size: tuple[int, ...] | torch.Size | int = (),
        device: str | torch.device = "cpu",
        seed: int | None = None,
        **overrides,
    ) -> None:
        base = asdict(cfg) if cfg is not None else {}
        base.update(overrides)
        self.cfg = TrackingConfig.from_kwargs(**base)
        if isinstance(batch_size, int):
            batch_size = (batch_size,)
        batch_size = torch.Size(batch_size)
        if any(b < 1 for b in batch_size):
            raise ValueError(f"batch_size entries must be >= 1, got {tuple(batch_size)}")
        super().__init__(device=device, batch_size=batch_size)
        c = self.cfg
        self.n = c.n_uavs
        self.m = c.n_targets
        self.n_slots = 1 + min(c.max_neighbours, self.n - 1)  # K
        self.n_obs = min(c.max_obs_targets, self.m)  # K_T
        self._bf = max(1, batch_size.numel())
        self._boundary_range = c.boundary_range
        self._rates = heading_rates(c.n_actions, math.radians(c.uav_max_turn_rate)).to(self.device)
        self._target_rate = math.radians(c.target_max_turn_rate)
        grid = CellGrid(c.map_size, max(c.comm_range, 2 * c.obs_range))
        pairs = self.n * max(self.n, self.m)
        use_grid = c.neighbour_search == "grid" or (c.neighbour_search == "auto" and pairs > DENSE_PAIR_LIMIT)
        if use_grid and not grid.usable:
            if c.neighbour_search == "grid":
                raise ValueError(
                    f"env.neighbour_search='grid' needs map_size >= 3 * max(comm_range, 2 * obs_range) "
                    f"= {3 * max(c.comm_range, 2 * c.obs_range)}, got map_size={c.map_size}"
                )
            use_grid = False
        self._grid = grid if use_grid else None
        #: the targets' own grid, cells of d_o (the only radius a target is searched in), 2.5x finer
        #: than the UAVs' for Table 1's ranges: 36 instead of 90 target candidates per UAV at 1000 UAVs.
        self._target_grid = CellGrid(c.map_size, c.obs_range) if use_grid else None
        self._rng = torch.Generator(device=self.device)
        self._comm_rng = torch.Generator(device=self.device)
        self.channel = MessageChannel(
            c.msg_loss_prob, c.msg_error_prob, c.msg_noise_std, c.materialize_received, self._comm_rng
        )
        self.delay_line = DelayLine(c.msg_delay)  # msg_delay: broadcasts in flight (channel.py)
        self._own = torch.arange(self.n, device=self.device).view(1, self.n, 1)
        self._true = torch.ones(1, 1, 1, dtype=torch.bool, device=self.device)
        #: the search memory's grid (``search_memory``; None without it).
        self._search = SearchGrid(c.map_size, c.search_cell, self.device) if c.search_memory else None
        #: the search features, compiled with ``compile_search`` (its ``compile_s``: the compile time).
        self.search_features = CompiledSearchFeatures() if c.compile_search else search_features
        self._make_specs()
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self.set_seed(seed)
        self._state: dict[str, torch.Tensor] | None = None

    # ------------------------------------------------------------------ specs
    def _make_specs(self) -> None:
        """The specs (:func:`uavcomm.envs.specs.make_specs`)."""
        specs = make_specs(self.cfg, self.n, self.m, self.n_slots, self.n_obs, self.device)
        for name, spec in specs.items():
            setattr(self, name, spec)

    # ------------------------------------------------------------------ seeding
    def _set_seed(self, seed: int | None) -> None:
        if seed is None:
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self._rng.manual_seed(int(seed))
        self._comm_rng.manual_seed(int(seed) ^ 0x5DEECE66D)

    def rng_state_dict(self) -> dict[str, torch.Tensor]:
        """The states of the env's generators: ``rng`` (starts, target turns) and ``comm_rng`` (the
        message channel, 6.5); :meth:`load_rng_state_dict` puts them back (a resumed run continues)."""
        return {"rng": self._rng.get_state(), "comm_rng": self._comm_rng.get_state()}

    def load_rng_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        """Restore :meth:`rng_state_dict`."""
        self._rng.set_state(state["rng"])
        self._comm_rng.set_state(state["comm_rng"])

    def set_comm_failure(self, loss_prob: float | None = None, error_prob: float | None = None) -> None:
        """Change message loss / error probabilities without rebuilding the env (6.5)."""
        self.channel.set_failure(loss_prob=loss_prob, error_prob=error_prob)

    # ------------------------------------------------------------------ world
    def _uniform(self, *shape: int, low: float = 0.0, high: float = 1.0) -> torch.Tensor:
        u = torch.rand(shape, generator=self._rng, device=self.device)
        return low + (high - low) * u

    def _initial_state(self) -> dict[str, torch.Tensor]:
        c, bf = self.cfg, self._bf
        if c.uav_start == "uniform":
            uav_pos = self._uniform(bf, 2, self.n, high=c.map_size)
        else:
            half = min(c.comm_range, c.map_size) / 2
            uav_pos = self._uniform(bf, 2, self.n, low=c.map_size / 2 - half, high=c.map_size / 2 + half)
        state = {
            "uav_pos": uav_pos,
            "uav_heading": self._uniform(bf, self.n, low=-math.pi, high=math.pi),
            "target_pos": self._uniform(bf, 2, self.m, high=c.map_size),
            "target_heading": self._uniform(bf, self.m, low=-math.pi, high=math.pi),
            "step_count": torch.zeros(bf, 1, dtype=torch.int64, device=self.device),
            "messages": torch.zeros(bf, self.n, c.msg_dim, device=self.device),
        }
        pending = self.delay_line.initial(bf, self.n, c.msg_dim, self.device)
        if pending is not None:  # msg_delay > 0: [Bf, k, n, d] broadcasts in flight
            state["pending"] = pending
        if self._search is not None:  # search_memory: [Bf, n, G²] the step each cell was last seen
            state["search_memory"] = self._search.initial(bf, self.n)
            state["search_beacon"] = uav_pos  # [Bf, 2, n] where each UAV was when it sent its message
        return state

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        fresh = self._initial_state()
        mask = None
        if tensordict is not None and self._state is not None:
            mask = tensordict.get("_reset", None)
        if mask is None or self._state is None:
            self._state = fresh
        else:
            mask = mask.reshape(self._bf)
            self._state = {
                key: torch.where(mask.view(-1, *([1] * (val.dim() - 1))), fresh[key], val)
                for key, val in self._state.items()
            }
        return self._observe(reward=False)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        c, s, bf, dt = self.cfg, self._state, self._bf, self.cfg.dt
        action = tensordict.get(K.ACTION)
        message = tensordict.get(K.MESSAGE, None)
        if c.validate_actions:
            check_action(action, message, self.batch_size, self.n, c)
        rate = self._rates[action.reshape(bf, self.n).long()]

        heading = s["uav_heading"]
        step = torch.stack([torch.cos(heading), torch.sin(heading)], 1) * (c.uav_speed * dt)
        uav_pos, uav_heading = keep_in_area(
            s["uav_pos"] + step, wrap_angle(heading + rate * dt), c.map_size, c.uav_boundary
        )

        t_heading = s["target_heading"]
        t_step = torch.stack([torch.cos(t_heading), torch.sin(t_heading)], 1) * (c.target_speed * dt)
        t_rate = self._uniform(bf, self.m, low=-self._target_rate, high=self._target_rate)
        target_pos, target_heading = keep_in_area(
            s["target_pos"] + t_step, wrap_angle(t_heading + t_rate * dt), c.map_size, c.target_boundary
        )
        pending = s.get("pending")
        if message is None:  # the UAVs repeat their last broadcast
            sent = s["messages"] if pending is None else self.delay_line.latest(pending)
        else:
            sent = message.reshape(bf, self.n, c.msg_dim).to(torch.float32)
        messages = self.delay_line.push(pending, sent)  # m_{t-k}, delivered at t+1 (k = 0: m_t)
        self._state = {
            "uav_pos": uav_pos,
            "uav_heading": uav_heading,
            "target_pos": target_pos,
            "target_heading": target_heading,
            "step_count": s["step_count"] + 1,
            "messages": messages,
            **({} if pending is None else {"pending": pending}),
            **(
                {}
                if self._search is None
                else {"search_memory": s["search_memory"], "search_beacon": s["uav_pos"]}
            ),
        }
        return self._observe(reward=True)

    # ------------------------------------------------------------------ observation
    def _observe(self, reward: bool) -> TensorDictBase:
        """The step's TensorDict on the current state: the observation (:meth:`_observation`), the
        reward terms (:meth:`reward_terms`, Eq. 6-9), the metrics (Eq. 27-30,
        :func:`~uavcomm.envs.metrics.swarm_metrics`) and the state; ``reward``: also
        ``("agents", "reward")`` (not at reset)."""
        c, s, n, dev = self.cfg, self._state, self.n, self.device
        uav_pos, heading = s["uav_pos"], s["uav_heading"]  # [Bf, 2, n], [Bf, n]
        # every target and every other UAV count (Eq. 6-7, 28-30), not only the K_T / K - 1 shown
        tc = near_candidates(uav_pos, s["target_pos"], False, self.n_obs, self._target_grid)
        in_view = indicator(c.obs_range - tc.dist)  # [Bf, n, C_T] float 0/1
        uc = near_candidates(uav_pos, uav_pos, True, self.n_slots - 1, self._grid)
        watchers = target_watchers(tc, in_view, self.m, self._grid is None)  # [Bf, m]
        terms = self.reward_terms(tc, in_view, uc)
        shape = self.batch_size
        out = self._observation(tc, in_view, uc)
        out[K.TRACKING_REWARD] = terms["tracking"].view(*shape, n, 1)
        out[K.REPEATED_PENALTY] = terms["repeated"].view(*shape, n, 1)
        out[K.BOUNDARY_PENALTY] = terms["boundary"].view(*shape, n, 1)
        if reward:
            out[K.REWARD] = terms["reward"].view(*shape, n, 1)
        truncated = (s["step_count"] >= c.max_steps).view(*shape, 1)
        out.update(
            {
                K.UAV_POS: uav_pos.transpose(1, 2).reshape(*shape, n, 2),
                K.UAV_HEADING: heading.view(*shape, n),
                K.TARGET_POS: s["target_pos"].transpose(1, 2).reshape(*shape, self.m, 2),
                K.TARGET_HEADING: s["target_heading"].view(*shape, self.m),
                K.STEP_COUNT: s["step_count"].view(*shape, 1),
                **swarm_metrics(terms["reward"], watchers, in_view, self.m, shape),
                K.DONE: truncated,
                K.TERMINATED: torch.zeros_like(truncated),
                K.TRUNCATED: truncated,
            }
        )
        tree = nested_dict(out)
        tree[K.AGENTS] = TensorDict(tree[K.AGENTS], batch_size=(*shape, n), device=dev)
        return TensorDict(tree, batch_size=shape, device=dev)

    # ------------------------------------------------------------------ reward and metrics
    def reward_terms(self, tc: Candidates, in_view: torch.Tensor, uc: Candidates) -> dict[str, torch.Tensor]:
        """The reward of every UAV, ``[Bf, n]`` each (VMAS style: the env's own method).

        ``tracking``: Eq. 6 summed over the targets in view, sum_k 1 + (r_o - d_k) / r_o;
        ``repeated``: Eq. 7 over every other UAV; ``boundary``: Eq. 8; ``reward``: their sum,
        Eq. 9.  ``tc`` / ``in_view``: the target candidates ``[Bf, n, C_T]`` and which are in
        view; ``uc``: the other UAVs.
        """
        c, r_o = self.cfg, self.cfg.obs_range
        r_tar = (in_view * (2.0 - tc.dist / r_o)).sum(-1)  # Eq. 6
        r_rt = repeated_penalty(uc.dist, r_o)  # Eq. 7
        pos = self._state["uav_pos"]
        r_bound = boundary_penalty(pos[:, 0], pos[:, 1], c.map_size, r_o)  # Eq. 8
        return {"tracking": r_tar, "repeated": r_rt, "boundary": r_bound, "reward": r_tar + r_rt + r_bound}

    # ------------------------------------------------------------------ observation
    def _observation(self, tc: Candidates, in_view: torch.Tensor, uc: Candidates) -> dict:
        """o^i and what the UAVs hear, at their keys: o_B ``[*B, n, 6(+4)]`` and o_T
        ``[*B, n, K_T, 4]`` (4.1.2), the neighbour graph ``[*B, n, K]`` (4.2, nearest first over the
        cap), the channel's delivery (5.1, failures 6.5) and, with ``env.peers``, the peers."""
        c, s, n = self.cfg, self._state, self.n
        heading = s["uav_heading"]
        ch, sh = torch.cos(heading).unsqueeze(-1), torch.sin(heading).unsqueeze(-1)  # [Bf, n, 1]
        targets, sel = target_view(
            tc, in_view, s["target_heading"], ch, sh, self.n_obs, c, every_target=self._grid is None
        )
        nsel = select_within(uc, indicator(c.comm_range - uc.dist), self.n_slots - 1)
        own = self._own.expand(self._bf, n, 1)
        neighbours = torch.cat([own, torch.where(nsel.mask, nsel.take(uc.index), own)], -1)
        neighbours_mask = torch.cat([self._true.expand(self._bf, n, 1), nsel.mask], -1)
        ux, uy = s["uav_pos"][:, 0], s["uav_pos"][:, 1]
        L = c.map_size
        walls = (torch.stack([ux, L - ux, uy, L - uy], -1) / self._boundary_range).clamp_(max=1.0)
        boundary = torch.cat([walls, ch, sh], -1)
        received_mask, received_messages, received_error = self.channel.deliver(
            s["messages"], neighbours, neighbours_mask
        )
        if self._search is not None:  # search_memory: mark what was seen, 4 more o_B entries
            found = observe_search(
                c, s, self._search, neighbours, received_mask, received_error, self.search_features
            )
            boundary = torch.cat([boundary, found], -1)
        shape, kk, kt = self.batch_size, self.n_slots, self.n_obs
        out = {
            K.OBS_BOUNDARY: boundary.view(*shape, n, c.boundary_dim),
            K.OBS_TARGETS: targets.view(*shape, n, kt, 4),
            K.OBS_TARGETS_MASK: sel.mask.reshape(*shape, n, kt),
            K.NEIGHBOURS: neighbours.view(*shape, n, kk),
            K.NEIGHBOURS_MASK: neighbours_mask.view(*shape, n, kk),
            K.RECEIVED_MASK: received_mask.view(*shape, n, kk),
            K.MESSAGES: s["messages"].view(*shape, n, c.msg_dim),
        }
        if c.peers:  # privileged neighbour geometry for a centralised critic (keys.PEERS)
            out[K.PEERS] = peer_view(uc, nsel, heading, ch, sh, c).view(*shape, n, kk - 1, 4)
            out[K.PEERS_MASK] = nsel.mask.reshape(*shape, n, kk - 1)
        if received_messages is not None:
            out[K.RECEIVED_MESSAGES] = received_messages.view(*shape, n, kk, c.msg_dim)
            out[K.RECEIVED_ERROR] = received_error.view(*shape, n, kk)
        return out
