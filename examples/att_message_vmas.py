"""Train Att-Message (pi_a + pi_c, Eq. 12-22) on torchrl's ``VmasEnv("navigation")`` with the uavcomm kit.

The user's code is the two functions below (22 lines beyond imports, with the two option dicts):
``make_env`` (4 lines) composes the VMAS task with three kit transforms, ``train`` (16 lines)
builds the networks from the env's action spec (N_a = 9 here) and trains both losses on
rollouts from a torchrl ``Collector``:

* :class:`~uavcomm.kit.EntityView`: VMAS's flat observation ``[pos 2, vel 2, pos - goal 2,
  lidar 12]`` as own features (all 18) plus one observed entity, the goal offset;
* :class:`~uavcomm.kit.NeighbourGraph`: the single-hop graph within ``radius`` from x, y
  (the first two observation columns);
* :class:`~uavcomm.kit.MessageRelay`: pi_c's message at t is the neighbours' input at t+1.

``ActionValueLoss`` (Eq. 17-20) trains pi_a and Q, ``CommunicationLoss(next_action="rollout")``
(Eq. 21-22) trains pi_c with a_{t+1} read from the rollout's time dimension.

Run:  ``pip install 'uavcomm[vmas]' && python examples/att_message_vmas.py`` (300 updates, about
30 s on one CPU thread; ``--updates 20`` for a smoke run).  Seed 0: reward per agent-step
-0.006 -> +0.249 over training, deterministic evaluation +0.298 against -0.035 for random actions
(docs/kit.md).
"""

from __future__ import annotations

import argparse
import json
import time

import torch
from tensordict.nn import InteractionType, set_interaction_type
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, ReplayBuffer
from torchrl.envs import Compose, EnvBase, StepCounter, TransformedEnv, VmasEnv

from uavcomm.kit import VIEW_KEYS, EntityView, MessageRelay, NeighbourGraph, module_dims
from uavcomm.modules import AlgorithmConfig, build_algorithm
from uavcomm.objectives import ActionValueLoss, CommunicationLoss

OBS = ("agents", "observation")
QUIET = dict(auto_register_policy_transforms=False)  # torchrl 0.15's collector asks for it


# ----------------------------------------------------------------------------- the user's code
#: categorical actions (N_a = 9); the distance shaping x10 so it outweighs the collision penalty (-1)
SCENARIO = dict(continuous_actions=False, pos_shaping_factor=10.0)
#: switches beyond the paper (README, "Switches beyond the paper") that let a few hundred updates learn
LOSS = dict(target="expected", actor_objective="expected", entropy_coeff=0.001, target_update_interval=1)


def make_env(num_envs: int = 32, n_agents: int = 4, max_steps: int = 50, msg_dim: int = 16, seed: int = 0):
    base = VmasEnv("navigation", num_envs=num_envs, n_agents=n_agents, seed=seed, **SCENARIO)
    own_and_goal = EntityView(OBS, entities=(4, 6), entity_dim=2, mask="all")  # own: all 18 columns
    graph = NeighbourGraph(OBS, columns=(0, 2), radius=0.5, max_neighbours=3)  # x, y: columns 0 and 1
    return TransformedEnv(base, Compose(StepCounter(max_steps), own_and_goal, graph, MessageRelay(msg_dim)))


def train(env: EnvBase, updates: int = 300, per_batch: int = 10, steps: int = 25, msg_dim: int = 16):
    cfg = AlgorithmConfig.preset("att_message", msg_dim=msg_dim, hidden_sizes=[64, 64], code_dim=64)
    mods = build_algorithm(cfg, action_spec=env.full_action_spec, keys=VIEW_KEYS, **module_dims(env))
    q_loss = ActionValueLoss(mods.actor, mods.qvalue, **LOSS)  # Eq. 17-20: pi_a and Q, keys from the modules
    c_loss = CommunicationLoss(mods.communicator, mods.actor, mods.qvalue, next_action="rollout")  # Eq. 21-22
    optim, target_update = torch.optim.Adam(mods.parameters(), lr=1e-3), q_loss.make_target_updater()
    frames, batches, log = env.batch_size.numel() * steps, updates // per_batch, []  # [num_envs, steps]
    collector = Collector(env, mods.policy, frames_per_batch=frames, total_frames=frames * batches, **QUIET)
    replay = ReplayBuffer(storage=LazyTensorStorage(8 * env.batch_size.numel()), batch_size=4)
    for data in collector:  # [num_envs, steps]; the replay holds [steps]-long pieces of trajectories
        replay.extend(data)
        for _ in range(per_batch):
            losses = q_loss(batch := replay.sample()).update(c_loss(batch))  # batch: [4, steps]
            (losses["loss_qvalue"] + losses["loss_actor"] + losses["loss_communication"]).backward()
            optim.step(), optim.zero_grad(), target_update.step()
        log.append({"reward": data["next", "agents", "reward"].mean(), **losses.detach()})
    return mods, log


# ----------------------------------------------------------------------------- reporting
def evaluate(env: EnvBase, policy=None, steps: int = 50) -> float:
    """Mean reward per agent-step of one deterministic ``steps``-step rollout (``policy=None``: random)."""
    with torch.no_grad(), set_interaction_type(InteractionType.DETERMINISTIC):
        td = env.rollout(steps, policy, break_when_any_done=False)
    return float(td["next", "agents", "reward"].mean())


def main(
    updates: int = 300,
    num_envs: int = 32,
    n_agents: int = 4,
    seed: int = 0,
    threads: int = 1,
    per_batch: int = 10,
) -> dict:
    torch.set_num_threads(
        threads
    )  # these small networks are fastest on one thread (and share the cores well)
    torch.manual_seed(seed)
    env = make_env(num_envs=num_envs, n_agents=n_agents, seed=seed)
    start = time.perf_counter()
    mods, log = train(env, updates=updates, per_batch=per_batch)
    seconds = time.perf_counter() - start
    eval_env = make_env(num_envs=num_envs, n_agents=n_agents, seed=seed + 1000)
    log = [{k: float(v) for k, v in row.items()} for row in log]
    first, last = log[: max(1, len(log) // 4)], log[-max(1, len(log) // 4) :]

    def mean(rows: list[dict], key: str) -> float:
        return sum(r[key] for r in rows) / len(rows)

    result = {
        "updates": len(log) * per_batch,
        "n_actions": mods.action_net.n_actions,
        "seconds": round(seconds, 1),
        "train_reward_first_quarter": mean(first, "reward"),
        "train_reward_last_quarter": mean(last, "reward"),
        "eval_reward_random": evaluate(eval_env),
        "eval_reward_trained": evaluate(eval_env, mods.policy),
        "loss_qvalue_last": log[-1]["loss_qvalue"],
        "loss_communication_last": log[-1]["loss_communication"],
        "message_abs_last": log[-1]["message_abs"],
    }
    r = result
    print(
        f"Att-Message on VmasEnv('navigation'), {num_envs} envs x {n_agents} agents, N_a = {r['n_actions']}: "
        f"{r['updates']} updates in {seconds:.0f} s; training reward per agent-step "
        f"{r['train_reward_first_quarter']:+.4f} (first quarter) -> {r['train_reward_last_quarter']:+.4f} "
        f"(last quarter); deterministic evaluation {r['eval_reward_trained']:+.4f} "
        f"(random policy {r['eval_reward_random']:+.4f})"
    )
    print(json.dumps(result))
    return result


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--updates", type=int, default=300)
    p.add_argument("--num-envs", type=int, default=32)
    p.add_argument("--agents", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args()
    main(a.updates, a.num_envs, a.agents, a.seed, a.threads)
