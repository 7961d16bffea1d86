"""Run the Att-Message policy (pi_a + pi_c, paper Eq. 12-16) on a multi-agent TorchRL env that is not ours.

The environment below, ``CoverEnv``, is a tiny batched ``EnvBase`` written for
this example (MPE-"simple spread"-like): ``n`` agents on the unit square,
``m`` landmarks, 5 discrete moves, a shared coverage reward.  Its observation
is a flat MPE-style vector ``[own x, own y, (landmark - own) * m]`` and it
knows nothing about messages or neighbours.

The composability kit (:mod:`uavcomm.kit`) supplies the rest, as three transforms:

1. :class:`~uavcomm.kit.EntityView`: the flat observation as own features ``[B, n, 2]`` and
   the landmarks as the observed entity set ``[B, n, m, 2]`` + mask (o_B / o_T's roles);
2. :class:`~uavcomm.kit.NeighbourGraph`: the single-hop graph within a radius from x, y
   (slot 0 = self, nearest first beyond the cap, padding = own index);
3. :class:`~uavcomm.kit.MessageRelay`: what the policy writes at step t is the sender-layout
   ``messages`` at step t+1 (zeros at reset).

``build_algorithm`` reads N_a = 5 from the env's action spec.  Training on such an env:
``examples/att_message_vmas.py`` (its ``train`` takes any env composed this way).

Run:  ``python examples/att_message_on_foreign_env.py`` (about a second on CPU).
"""

from __future__ import annotations

import argparse
import time

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import InteractionType, set_interaction_type
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import Compose, EnvBase, TransformedEnv
from torchrl.envs.utils import check_env_specs

from uavcomm.kit import VIEW_KEYS, EntityView, MessageRelay, NeighbourGraph, module_dims
from uavcomm.modules import AlgorithmConfig, build_algorithm

OBS = ("agents", "observation")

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


# ----------------------------------------------------------------------------- run
def make_env(
    n_agents: int = 8, n_landmarks: int = 6, batch: int = 4, max_steps: int = 50, msg_dim: int = 16, seed=0
):
    """``CoverEnv`` with the kit: landmarks as the observed entities, graph from x, y, message relay."""
    base = CoverEnv(n_agents=n_agents, n_landmarks=n_landmarks, batch=batch, max_steps=max_steps, seed=seed)
    view = EntityView(OBS, own=(0, 2), entities=(2, 2 + 2 * n_landmarks), entity_dim=2, mask="all")
    graph = NeighbourGraph(OBS, columns=(0, 2), radius=0.4, max_neighbours=4)  # x, y are columns 0, 1
    return TransformedEnv(base, Compose(view, graph, MessageRelay(msg_dim)))


def main(steps: int = 50, n_agents: int = 8, batch: int = 4, seed: int = 0) -> dict:
    torch.manual_seed(seed)
    env = make_env(n_agents=n_agents, batch=batch, max_steps=steps, seed=seed)
    check_env_specs(env)  # a well-formed TorchRL env, with the kit's keys in its specs
    cfg = AlgorithmConfig.preset("att_message", msg_dim=16, hidden_sizes=[64, 32], code_dim=32, gat_dim=16)
    mods = build_algorithm(
        cfg, action_spec=env.full_action_spec, keys=VIEW_KEYS, seed=seed, **module_dims(env)
    )
    start = time.perf_counter()
    with torch.no_grad(), set_interaction_type(InteractionType.RANDOM):
        td = env.rollout(steps, mods.policy)  # [batch, steps]: the policy writes action and message
    elapsed = time.perf_counter() - start
    result = {
        "steps": td.shape[-1],
        "n_actions": mods.action_net.n_actions,
        "mean_return": float(td["next", "agents", "reward"][..., 0, 0].sum(-1).mean()),
        "message_abs_max": float(td["agents", "message"].abs().max()),
        "seconds": elapsed,
    }
    print(
        f"Att-Message on CoverEnv: {batch} envs x {n_agents} agents x {steps} steps in {elapsed:.2f} s, "
        f"N_a = {result['n_actions']}, mean return {result['mean_return']:.3f}, "
        f"|message| <= {result['message_abs_max']:.3f}"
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
