"""Run the Att-Message policy (pi_a + pi_c, paper Eq. 12-16) on a multi-agent TorchRL env that is not ours.

The environment below, ``CoverEnv``, is a tiny batched ``EnvBase`` written for
this example (MPE-"simple spread"-like): ``n`` agents on the unit square,
``m`` landmarks, 5 discrete moves, a shared coverage reward.  Its observation
is a flat MPE-style vector ``[own x, own y, (landmark - own) * m]`` and it
knows nothing about messages.

The example shows the three things needed to reuse :mod:`uavcomm.modules`:

1. map the foreign observation into the entity + mask layout (own features
   ``[B, n, 4]`` instead of o_B, landmarks within a sensing radius as the
   "targets" ``[B, n, K_T, 2]`` + mask): :func:`to_entity_layout`;
2. build the single-hop neighbour graph from agent positions (radius graph,
   nearest K first, slot 0 = self, padding = own index):
   :func:`radius_knn_graph`;
3. relay the messages: what the policy writes at step t is the sender-layout
   ``messages`` at step t+1 (zeros at reset).

The uavcomm networks read and write the foreign tensordict directly through
custom :class:`~uavcomm.modules.ModuleKeys`.

Run:  ``python examples/att_message_on_foreign_env.py`` (about a second on CPU).
"""

from __future__ import annotations

import argparse
import time

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import InteractionType, set_interaction_type
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase
from torchrl.envs.utils import check_env_specs, step_mdp

from uavcomm.modules import AlgorithmConfig, ModuleKeys, build_algorithm

MOVES = torch.tensor([[0.0, 0.0], [1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])


class CoverEnv(EnvBase):
    """Batched toy coverage task: ``batch_size=(B,)`` independent worlds stepped as one tensor program."""

    def __init__(
        self, n_agents: int = 8, n_landmarks: int = 6, batch: int = 4, max_steps: int = 50, seed: int = 0
    ):
        super().__init__(batch_size=torch.Size([batch]))
        self.n, self.m, self.max_steps, self.speed = n_agents, n_landmarks, max_steps, 0.05
        obs_dim = 2 + 2 * n_landmarks
        b, n = batch, n_agents
        self.observation_spec = Composite(
            agents=Composite(
                observation=Unbounded(shape=(b, n, obs_dim)),
                shape=(b, n),
            ),
            shape=(b,),
        )
        self.action_spec = Composite(
            agents=Composite(action=Categorical(n=len(MOVES), shape=(b, n), dtype=torch.int64), shape=(b, n)),
            shape=(b,),
        )
        self.reward_spec = Composite(
            agents=Composite(reward=Bounded(low=-2.0, high=0.0, shape=(b, n, 1)), shape=(b, n)), shape=(b,)
        )
        self.done_spec = Composite(
            done=Categorical(2, shape=(b, 1), dtype=torch.bool),
            terminated=Categorical(2, shape=(b, 1), dtype=torch.bool),
            truncated=Categorical(2, shape=(b, 1), dtype=torch.bool),
            shape=(b,),
        )
        self._set_seed(seed)

    def _set_seed(self, seed: int | None) -> None:
        self.rng = torch.Generator().manual_seed(0 if seed is None else seed)

    def _obs(self) -> torch.Tensor:
        rel = self.landmarks.unsqueeze(1) - self.pos.unsqueeze(2)  # [B, n, m, 2]
        return torch.cat([self.pos, rel.flatten(-2)], dim=-1)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        b = self.batch_size[0]
        self.pos = torch.rand(b, self.n, 2, generator=self.rng)
        self.landmarks = torch.rand(b, self.m, 2, generator=self.rng)
        self.t = torch.zeros(b, 1, dtype=torch.long)
        done = torch.zeros(b, 1, dtype=torch.bool)
        return TensorDict(
            {
                "agents": self._agents(observation=self._obs()),
                "done": done,
                "terminated": done.clone(),
                "truncated": done.clone(),
            },
            batch_size=self.batch_size,
        )

    def _agents(self, **entries: torch.Tensor) -> TensorDict:
        """The per-agent group with batch ``[B, n]``, as in the spec (VMAS layout)."""
        return TensorDict(entries, batch_size=(*self.batch_size, self.n))

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        move = MOVES[tensordict["agents", "action"]]  # [B, n, 2]
        self.pos = (self.pos + self.speed * move).clamp(0.0, 1.0)
        self.t = self.t + 1
        cover = torch.cdist(self.landmarks, self.pos).amin(-1).mean(-1)  # [B]
        reward = (-cover).clamp(min=-2.0)[:, None, None].expand(-1, self.n, 1)
        truncated = self.t >= self.max_steps
        return TensorDict(
            {
                "agents": self._agents(observation=self._obs(), reward=reward.clone()),
                "done": truncated.clone(),
                "terminated": torch.zeros_like(truncated),
                "truncated": truncated,
            },
            batch_size=self.batch_size,
        )


# ----------------------------------------------------------------------------- adapters
def to_entity_layout(obs: torch.Tensor, n_landmarks: int, sense_radius: float, k_targets: int):
    """Flat obs ``[B, n, 2 + 2m]`` -> (own ``[B, n, 4]``, landmarks ``[B, n, K_T, 2]``, mask ``[B, n, K_T]``).

    Own features: distances to the W, E, S, N edges (the analogue of o_B).  The
    landmarks within ``sense_radius`` become the observed entities, nearest
    first, relative position / radius, zero-padded with mask False.
    """
    pos = obs[..., :2]
    rel = obs[..., 2:].unflatten(-1, (n_landmarks, 2))  # [B, n, m, 2]
    dist = rel.norm(dim=-1)
    k = min(k_targets, n_landmarks)
    near_d, near_i = dist.topk(k, dim=-1, largest=False)  # nearest first
    targets = rel.gather(-2, near_i.unsqueeze(-1).expand(*near_i.shape, 2)) / sense_radius
    mask = near_d <= sense_radius
    targets = torch.where(mask.unsqueeze(-1), targets, torch.zeros(()))
    own = torch.cat([pos, 1.0 - pos], dim=-1)[..., [0, 2, 1, 3]]  # W, E, S, N
    return own, targets, mask


def radius_knn_graph(pos: torch.Tensor, radius: float, k: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Single-hop graph: ``pos [B, n, 2]`` -> ``neighbours [B, n, 1 + k]`` int64 and ``mask`` bool.

    Slot 0 is the agent itself (always True); then up to ``k`` agents within
    ``radius``, nearest first; padded slots hold the agent's own index.
    """
    b, n, _ = pos.shape
    d = torch.cdist(pos, pos)  # [B, n, n]
    eye = torch.eye(n, dtype=torch.bool)
    d = d.masked_fill(eye, float("inf"))
    kk = min(k, n - 1)
    own = torch.arange(n).expand(b, n).unsqueeze(-1)
    if kk == 0:
        return own, torch.ones(b, n, 1, dtype=torch.bool)
    near_d, near_i = d.topk(kk, dim=-1, largest=False)
    ok = near_d <= radius
    nb = torch.where(ok, near_i, own)
    neighbours = torch.cat([own, nb], dim=-1)
    mask = torch.cat([torch.ones(b, n, 1, dtype=torch.bool), ok], dim=-1)
    return neighbours, mask


# ----------------------------------------------------------------------------- run
def main(steps: int = 50, n_agents: int = 8, batch: int = 4, seed: int = 0) -> dict:
    torch.manual_seed(seed)
    env = CoverEnv(n_agents=n_agents, n_landmarks=6, batch=batch, max_steps=steps, seed=seed)
    check_env_specs(env)  # a well-formed TorchRL env, independent of uavcomm
    sense_radius, comm_radius, k_nb, k_targets = 0.3, 0.4, 4, 4

    # the uavcomm modules read/write the foreign tensordict under these keys
    keys = ModuleKeys(
        boundary=("agents", "own"),
        targets=("agents", "landmarks"),
        targets_mask=("agents", "landmarks_mask"),
        messages=("agents", "comm", "messages"),
        neighbours=("agents", "comm", "neighbours"),
        received_mask=("agents", "comm", "mask"),
        message=("agents", "comm", "out"),
    )
    cfg = AlgorithmConfig.preset("att_message", msg_dim=16, hidden_sizes=[64, 32], code_dim=32, gat_dim=16)
    mods = build_algorithm(cfg, n_actions=len(MOVES), boundary_dim=4, target_dim=2, keys=keys, seed=seed)

    td = env.reset()
    messages = torch.zeros(batch, n_agents, mods.msg_dim)  # nothing was sent before t = 0
    total_reward = torch.zeros(batch)
    start = time.perf_counter()
    with torch.no_grad(), set_interaction_type(InteractionType.RANDOM):
        for _ in range(steps):
            obs = td["agents", "observation"]
            own, lm, lm_mask = to_entity_layout(obs, env.m, sense_radius, k_targets)
            nb, nb_mask = radius_knn_graph(obs[..., :2], comm_radius, k_nb)
            td.update(
                {
                    keys.boundary: own,
                    keys.targets: lm,
                    keys.targets_mask: lm_mask,
                    keys.messages: messages,
                    keys.neighbours: nb,
                    keys.received_mask: nb_mask,
                }
            )
            td = mods.policy(td)  # writes ("agents","action") and the message under keys.message
            messages = td.get(keys.message)  # broadcast: delivered to the neighbours at t + 1
            td = env.step(td)
            total_reward += td["next", "agents", "reward"][:, 0, 0]
            td = step_mdp(td)
    elapsed = time.perf_counter() - start
    result = {
        "steps": steps,
        "mean_return": float(total_reward.mean()),
        "message_abs_max": float(messages.abs().max()),
        "seconds": elapsed,
    }
    print(
        f"Att-Message on CoverEnv: {batch} envs x {n_agents} agents x {steps} steps in {elapsed:.2f} s, "
        f"mean return {result['mean_return']:.3f}, |message| <= {result['message_abs_max']:.3f}"
    )
    return result


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=50)
    p.add_argument("--agents", type=int, default=8)
    p.add_argument("--batch", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    a = p.parse_args()
    main(a.steps, a.agents, a.batch, a.seed)
