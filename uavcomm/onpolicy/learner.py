"""The on-policy learner: collection on B swarms, MultiAgentGAE, and PPO epochs over BPTT chunks.

One iteration (:meth:`OnPolicyLearner.iteration`):

1. **collect** (:meth:`OnPolicyLearner.collect`): every swarm plays one full episode (``max_steps``
   steps) with π_a sampled; each step keeps o_t, the graph, the messages received, h_{t-1}, the
   action and its log-probability, the reward and the critic's inputs.  A ``[B, T_ep]`` TensorDict.
2. **advantages**: TorchRL's :class:`~torchrl.objectives.value.MultiAgentGAE` (γ, λ) with the
   critic on the root and ``"next"`` (episodes truncate at ``max_steps``: bootstrapped, not
   terminated).
3. **update**: the episodes are cut into chunks of T steps (``[B·T_ep/T, T]``: whole swarms, so the
   channel between UAVs stays inside a chunk) and shuffled into minibatches for ``epochs`` passes
   of TorchRL's :class:`~torchrl.objectives.multiagent.MAPPOLoss` (clipped ratio, entropy bonus,
   critic loss through :class:`~torchrl.modules.RunningValueNorm`).  The actor inside the loss is
   :class:`~uavcomm.modules.recurrent.RecurrentPolicyUnroll`: it re-runs the chunk from the stored
   h and messages of its first step, so the ratio's gradient reaches π_c through the neighbours'
   next decisions (backpropagation through the channel in time) unless ``differentiable=False``.

Parameters are shared across UAVs; execution is decentralised (π reads o^i, the received messages
and h^i); only the ``central`` critic reads the swarm's state, and only in training.

**Data parallel** (``world.size > 1``, under ``torchrun``): every worker collects its own B swarms
and runs the same minibatch schedule; the loss is wrapped in
:class:`~torch.nn.parallel.DistributedDataParallel`, so each step's gradient is the mean over the
workers' minibatches and the parameters stay identical.  DDP broadcasts the main worker's buffers
(the ``RunningValueNorm`` statistics) at every forward: the main worker's running statistics rule.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, set_interaction_type
from torch.nn.parallel import DistributedDataParallel
from torchrl.envs.utils import step_mdp
from torchrl.modules import ProbabilisticActor, RunningValueNorm
from torchrl.objectives.multiagent import MAPPOLoss
from torchrl.objectives.utils import ValueEstimators

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.modules.critic import STATE_VALUE, CentralCritic, CriticModule
from uavcomm.modules.recurrent import (
    RNN_STATE,
    RNN_STATE_PREV,
    RecurrentCommNet,
    RecurrentPolicyStep,
    RecurrentPolicyUnroll,
)
from uavcomm.onpolicy.collection import CollectorPolicy, make_collector
from uavcomm.onpolicy.config import PPOConfig
from uavcomm.utils.distributed import World, worker_seed

__all__ = ["OnPolicyLearner", "build_policy_net", "make_actor"]

#: the keys one collected step keeps (root), besides the critic's and the ``next`` entries.
_STEP_KEYS = (*K.OBS_KEYS, K.STEP_COUNT, K.ACTION, K.ACTION_LOG_PROB, RNN_STATE_PREV)
_GRAPH_KEYS = (K.MESSAGES, K.NEIGHBOURS, K.RECEIVED_MASK)
_STATE_KEYS = (K.UAV_POS, K.UAV_HEADING, K.TARGET_POS)
_NEXT_KEYS = (
    K.REWARD,
    K.DONE,
    K.TERMINATED,
    K.TRUNCATED,
    K.COVERAGE,
    *K.OBS_KEYS,
    K.STEP_COUNT,
    *_STATE_KEYS,
)


def build_policy_net(cfg: PPOConfig, env: TrackingConfig) -> RecurrentCommNet:
    """π_a + π_c of ``cfg`` for an env of ``env``'s o_B width and N_a."""
    return RecurrentCommNet(
        env.boundary_dim,
        env.n_actions,
        msg_dim=cfg.msg_dim,
        hidden=cfg.hidden,
        target_hidden=cfg.target_hidden,
        gru=cfg.gru,
        comm=cfg.comm,
        message=cfg.message,
        link_values=cfg.link_values,
        link_frame=cfg.link_frame,
        points=cfg.message_points,
    )


def make_actor(module: torch.nn.Module) -> ProbabilisticActor:
    """A Categorical ``ProbabilisticActor`` on ``("agents","logits")`` writing the action and its
    log-probability (argmax under ``InteractionType.DETERMINISTIC``)."""
    return ProbabilisticActor(
        module,
        in_keys={"logits": K.LOGITS},
        out_keys=[K.ACTION],
        distribution_class=torch.distributions.Categorical,
        return_log_prob=True,
        log_prob_key=K.ACTION_LOG_PROB,
        default_interaction_type=InteractionType.RANDOM,
    )


@dataclass
class IterationStats:
    """What one iteration did (logged per iteration)."""

    coverage: float
    reward: float
    loss_objective: float
    loss_critic: float
    entropy: float
    kl_approx: float
    clip_fraction: float
    collect_s: float
    update_s: float


class OnPolicyLearner:
    """Networks, loss, optimiser and one training iteration (see the module docstring)."""

    def __init__(
        self, cfg: PPOConfig, env: MultiTargetTrackingEnv, seed: int = 0, world: World | None = None
    ) -> None:
        self.cfg = cfg
        self.world = world or World()
        self.env = env
        self.device = torch.device(env.device)
        torch.manual_seed(seed)
        ec = env.cfg
        self.net = build_policy_net(cfg, ec).to(self.device)
        self.critic_net = CentralCritic(
            ec.boundary_dim,
            ec.map_size,
            ec.obs_range,
            ec.max_steps,
            hidden=cfg.hidden,
            central=cfg.critic == "central",
        ).to(self.device)
        self.actor = make_actor(RecurrentPolicyStep(self.net))
        self.unroll = RecurrentPolicyUnroll(self.net, detach_messages=not cfg.differentiable)
        self.unroll_actor = make_actor(self.unroll)
        self.critic = CriticModule(self.critic_net)
        self.loss = MAPPOLoss(
            self.unroll_actor,
            self.critic,
            value_norm=RunningValueNorm(shape=1).to(self.device) if cfg.value_norm else None,
            clip_epsilon=cfg.clip_epsilon,
            entropy_coeff=cfg.entropy_coeff,
            critic_coeff=cfg.critic_coeff,
            normalize_advantage=True,
        )
        self.loss.set_keys(
            reward=K.REWARD,
            action=K.ACTION,
            sample_log_prob=K.ACTION_LOG_PROB,
            value=STATE_VALUE,
            done=K.DONE,
            terminated=K.TERMINATED,
        )
        # shifted: V(s_t) and V(s_{t+1}) in one critic call over T + 1 steps (TorchRL inserts the true
        # next state after a reset), half the critic's work of the two-call form, the same numbers
        self.loss.make_value_estimator(
            ValueEstimators.MAGAE, gamma=cfg.gamma, lmbda=cfg.lmbda, deactivate_vmap=True, shifted=True
        )
        params = list(self.net.parameters()) + list(self.critic_net.parameters())
        self.optim = torch.optim.Adam(params, lr=cfg.lr)
        self.params = params  # π and the critic: what the optimiser and the gradient clip see
        self.iterations = 0
        self.loss_fn: torch.nn.Module = self.loss
        if self.world.distributed:  # gradients averaged over the workers (the main worker's init)
            detached = cfg.msg_dim > 0 and not cfg.differentiable  # π_c gets no gradient then
            self.loss_fn = DistributedDataParallel(self.loss, find_unused_parameters=detached)
            torch.manual_seed(worker_seed(seed, self.world.rank))  # each worker samples its own actions
        self.collector = None
        if cfg.collector_workers:  # TorchRL's multi-process collector (onpolicy/collection.py)
            self._collector_policy = CollectorPolicy(self.net, self.actor, env.n)
            first = self.world.rank * cfg.collector_workers
            self.collector = make_collector(
                self._collector_policy, env.cfg, cfg.num_envs, cfg.collector_workers, seed, first,
                str(self.device), cfg.collector_backend, cfg.ray_address,
            )  # fmt: skip
            self._batches = iter(self.collector)

    # ------------------------------------------------------------------ collection
    def _keep(self, td: TensorDictBase) -> TensorDictBase:
        """What the update reads of collected steps (root and ``next``), ``[*B]`` any shape."""
        keys = list(_STEP_KEYS) + list(_STATE_KEYS)
        if self.net.msg_dim:
            keys += list(_GRAPH_KEYS)
        kept = td.select(*keys)
        kept.set(K.NEXT, td.get(K.NEXT).select(*_NEXT_KEYS))
        return kept

    @torch.no_grad()
    def collect(self) -> TensorDictBase:
        """One full episode of every swarm (actions sampled): ``[B, max_steps]`` steps, in this
        process or, with ``collector_workers``, from TorchRL's multi-process collector."""
        if self.collector is not None:
            self._stop_if_a_worker_died()
            batch = next(self._batches)
            return self._keep(batch.reshape(-1, batch.shape[-1]))  # [B, T_ep]
        env = self.env
        td = env.reset()
        steps = []
        with set_interaction_type(InteractionType.RANDOM):
            for _ in range(env.cfg.max_steps):
                h_prev = td.get(RNN_STATE, None)
                if h_prev is None:
                    h_prev = self.net.initial_state((*env.batch_size, env.n), self.device)
                td.set(RNN_STATE_PREV, h_prev)
                td = self.actor(td)
                td = env.step(td)
                steps.append(self._keep(td))
                td = step_mdp(td, keep_other=True)
        return torch.stack(steps, dim=1)  # [B, T_ep]

    def _stop_if_a_worker_died(self) -> None:
        """A collector worker that has exited ends collection: the others are terminated (joined, then
        killed if need be) and a ``RuntimeError`` names it.  TorchRL's own check closes a terminated
        worker 0.1 s after signalling it, which raises ``ValueError`` when it has not exited yet."""
        procs = self.collector.procs
        dead = [(i, p.exitcode) for i, p in enumerate(procs) if not p._closed and not p.is_alive()]
        if not dead:
            return
        for p in procs:
            if not p._closed and p.is_alive():
                p.terminate()
                p.join(10)
                if p.is_alive():
                    p.kill()
                    p.join(10)
                p.close()
        i, code = dead[0]
        raise RuntimeError(f"At least one process failed: worker {i} (exit code {code}); collection stopped")

    def close(self) -> None:
        """Stop the collector's worker processes (none in-process)."""
        if self.collector is not None:
            self.collector.shutdown()
            self.collector = None

    # ------------------------------------------------------------------ update
    @torch.no_grad()
    def advantages(self, data: TensorDictBase) -> None:
        """GAE on ``data`` ``[B, T_ep]`` in place (``advantage``, ``value_target``): V(s_t) and
        V(s_{t+1}) from one critic call over the T + 1 states (the estimator reads which dimension
        is time from the batch's names)."""
        data.names = [None, "time"]
        self.loss.value_estimator(data)
        data.names = None

    def update(self, data: TensorDictBase) -> dict[str, float]:
        """GAE on ``data`` ``[B, T_ep]``, then ``epochs`` passes of minibatches of chunks."""
        cfg = self.cfg
        self.advantages(data)
        b, t_ep = data.batch_size
        chunks = data.reshape(b, t_ep // cfg.chunk, cfg.chunk).reshape(-1, cfg.chunk)
        n_chunks = chunks.batch_size[0]
        per_chunk = cfg.chunk * self.env.n
        mb = max(1, min(n_chunks, round(cfg.minibatch / per_chunk)))
        sums: dict[str, float] = {}
        count = 0
        for _ in range(cfg.epochs):
            order = torch.randperm(n_chunks, device=self.device)
            for start in range(0, n_chunks - mb + 1, mb):
                batch = chunks[order[start : start + mb]]
                out = self.loss_fn(batch)
                total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
                self.optim.zero_grad(set_to_none=True)
                total.backward()
                torch.nn.utils.clip_grad_norm_(self.params, cfg.max_grad_norm)
                self.optim.step()
                for key in ("loss_objective", "loss_critic", "entropy", "kl_approx", "clip_fraction"):
                    if key in out.keys():
                        sums[key] = sums.get(key, 0.0) + float(out[key].detach().mean())
                count += 1
        if self.collector is not None:
            self.collector.update_policy_weights_(self._collector_policy)  # the workers act with the new π
        return {k: v / max(count, 1) for k, v in sums.items()}

    def iteration(self) -> IterationStats:
        """Collect, then update; returns the iteration's figures."""
        t0 = time.perf_counter()
        data = self.collect()
        t1 = time.perf_counter()
        losses = self.update(data)
        t2 = time.perf_counter()
        self.iterations += 1
        return IterationStats(
            coverage=float(data.get((K.NEXT, *K.COVERAGE)).float().mean()),
            reward=float(data.get((K.NEXT, *K.REWARD)).mean()),
            loss_objective=losses.get("loss_objective", float("nan")),
            loss_critic=losses.get("loss_critic", float("nan")),
            entropy=losses.get("entropy", float("nan")),
            kl_approx=losses.get("kl_approx", float("nan")),
            clip_fraction=losses.get("clip_fraction", float("nan")),
            collect_s=t1 - t0,
            update_s=t2 - t1,
        )

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        return {
            "net": self.net.state_dict(),
            "critic": self.critic_net.state_dict(),
            "loss": self.loss.state_dict(),
            "optim": self.optim.state_dict(),
            "iterations": self.iterations,
        }

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(state["net"])
        self.critic_net.load_state_dict(state["critic"])
        self.loss.load_state_dict(state["loss"])
        self.optim.load_state_dict(state["optim"])
        self.iterations = int(state["iterations"])
