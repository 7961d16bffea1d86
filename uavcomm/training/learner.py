"""The learner of Algorithm 1: networks, losses, optimisers, replay, one update.

One :meth:`Learner.update` is lines 13–19 of Algorithm 1 (the replay's snapshots in the run
directory are :class:`~uavcomm.formats.replay_snapshot.ReplaySnapshots`):

* sample B_1 agent experiences from D1 and minimise L_Q (Eq. 17, 18) with the
  critic's optimiser, while the actor ascends δ·∇log π_a (Eq. 20) with its
  own optimiser (δ is detached, so neither loss reaches the other network);
* step the target updater (soft update every ``target_update_interval``
  updates, line 15);
* Att-Message only: sample B_2 sender experiences from D2 and ascend Eq. 22
  with π_c's optimiser, π_a and Q frozen.

With ``loss.action.demo_coeff > 0`` (beyond the paper) :meth:`Learner.store` labels every stored
UAV-step with the demonstrator's action a* (:data:`uavcomm.keys.EXPERT_ACTION`, the reference
controller run on the same state at collection time) and π_a's loss gains
``demo_coeff · (−log π_a(a*|o, c))``, scheduled like the entropy bonus.

The baselines use the same action loss; their messages (hidden layers) are
stored inputs (section 6.1).  Saving and restoring the learner (checkpoints, the fine-tuning
start, replay snapshots) is :mod:`uavcomm.training.learner_state`; the optimisers
:mod:`uavcomm.training.optim`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext

import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, set_interaction_type

from uavcomm import keys as K
from uavcomm.data import SwarmReplayBuffer
from uavcomm.data.config import ReplayConfig
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.evaluation.reference import ReferenceController
from uavcomm.formats.replay_snapshot import ReplaySnapshots
from uavcomm.modules import AlgorithmConfig, AlgorithmModules, build_algorithm
from uavcomm.objectives import ActionValueLoss, CommunicationLoss, MessageReconstructionLoss
from uavcomm.objectives.config import LossConfig
from uavcomm.training.config import TrainConfig, TrainerConfig
from uavcomm.training.learner_state import LearnerState
from uavcomm.training.optim import make_adam

__all__ = ["Learner", "NonFiniteLossError"]


def _no_timer(name: str) -> AbstractContextManager:
    return nullcontext()


class NonFiniteLossError(RuntimeError):
    """A loss became NaN or infinite; training stops and keeps the last good checkpoint."""


class Learner(LearnerState):
    """Networks, losses, optimisers and replay of one training run.

    Args:
        env: the (batched) environment, for the sizes.
        algorithm, loss, replay, trainer, seed, device: the components of a
            :class:`~uavcomm.training.config.TrainConfig` (the model; ``loss.action`` /
            ``loss.comm`` feed the two losses; the replay's arguments; optimisers, warm-up, update
            path, replay snapshots); :meth:`from_config` takes the whole config.
    """

    def __init__(
        self,
        env: MultiTargetTrackingEnv,
        *,
        algorithm: AlgorithmConfig,
        loss: LossConfig,
        replay: ReplayConfig,
        trainer: TrainerConfig,
        seed: int = 0,
        device: str = "cpu",
    ) -> None:
        self.algorithm, self.loss, self.trainer = algorithm, loss, trainer
        self.env_cfg = env.cfg
        dev = torch.device(device)
        dims = {
            "n_actions": env.cfg.n_actions,
            "boundary_dim": env.cfg.boundary_dim,
            "max_obs_targets": env.n_obs,
        }
        self.modules: AlgorithmModules = build_algorithm(algorithm, **dims, device=dev, seed=seed)
        self._build_losses(env, dev)
        self.replay = self._build_replay(env, replay, dev, seed)
        #: loss.action.demo_coeff: the demonstrator that labels every stored UAV-step with a*
        self.demonstrator: ReferenceController | None = None
        if loss.action.uses_demo:
            self.demonstrator = ReferenceController.named(
                loss.action.demo_expert, env.cfg, loss.action.demo_params
            ).to(dev)
        self.updates = 0
        #: the replay's snapshots in the run directory (the checkpoint's replay segments)
        self.snapshots = ReplaySnapshots(self.replay, enabled=trainer.checkpoint_replay, device=device)

    def _build_losses(self, env: MultiTargetTrackingEnv, dev: torch.device) -> None:
        """Eq. 17-20 (and its target updater), Eq. 22, the optional L_aux, and their optimisers."""
        m, loss, trainer = self.modules, self.loss, self.trainer
        self.action_loss = ActionValueLoss(m.actor, m.qvalue, **loss.action.kwargs())
        self.target_updater = self.action_loss.make_target_updater()
        self.comm_loss = (
            CommunicationLoss(m.communicator, m.actor, m.qvalue, **loss.comm.kwargs())
            if m.comm_net is not None and self.algorithm.message_source == "learned"
            else None  # a fixed message (message_source="observation") is not trained
        )
        impl = trainer.optimizer_impl
        self.optim_critic = make_adam(m.q_net.parameters(), trainer.lr_critic, impl)
        self.optim_actor = make_adam(m.action_net.parameters(), trainer.lr_actor, impl)
        # optional positive-signalling loss of pi_c (message_aux.coeff > 0): its decoder trains with pi_c
        aux = loss.comm.message_aux
        self.aux_loss = (
            MessageReconstructionLoss(
                m.comm_net.msg_dim,
                boundary_dim=env.cfg.boundary_dim,
                decoder=aux.decoder,
                comm_network=m.communicator,
            ).to(dev)
            if self.comm_loss is not None and aux.coeff > 0
            else None
        )
        comm_params = [] if m.comm_net is None else list(m.comm_net.parameters())
        if self.aux_loss is not None:
            comm_params += list(self.aux_loss.parameters())
        self.optim_comm = make_adam(comm_params, trainer.lr_comm, impl) if comm_params else None

    def _build_replay(
        self, env: MultiTargetTrackingEnv, replay: ReplayConfig, dev: torch.device, seed: int
    ) -> SwarmReplayBuffer:
        """D1/D2 (section 5.2.3) for this env, algorithm and losses."""
        loss = self.loss
        return SwarmReplayBuffer(
            replay.capacity,
            n_agents=env.n,
            batch_size=replay.batch_size,
            comm_batch_size=replay.resolved_comm_batch_size,
            comm_sampling=replay.comm_sampling,
            comm_require_next_action=self.comm_loss is not None and loss.comm.next_action == "stored",
            device=dev,
            seed=seed,
            store_peers=self.algorithm.critic_peers,
            # a message delay delivers m_{t-k} at t+1 and m_t at t+1+k (data/replay.py)
            message_delay=env.cfg.msg_delay if env.cfg.msg_dim > 0 else 0,
            # message error in training: the replay keeps the corrupted links and replays the noise
            message_error_std=(
                env.cfg.msg_noise_std if env.cfg.msg_error_prob > 0 and env.cfg.msg_dim > 0 else None
            ),
            extra_keys=(K.EXPERT_ACTION,) if loss.action.uses_demo else (),
        )

    @classmethod
    def from_config(cls, cfg: TrainConfig, env: MultiTargetTrackingEnv) -> Learner:
        """The learner of a whole :class:`~uavcomm.training.config.TrainConfig`."""
        return cls(
            env,
            algorithm=cfg.algorithm,
            loss=cfg.loss,
            replay=cfg.replay,
            trainer=cfg.trainer,
            seed=cfg.seed,
            device=cfg.device,
        )

    @property
    def eval_policy(self):
        """The policy that is evaluated and exported."""
        return self.modules.policy

    # ------------------------------------------------------------------ acting
    @torch.no_grad()
    def act(self, td: TensorDictBase) -> TensorDictBase:
        """π_c then π_a with sampled actions (exploration), written into ``td``."""
        with set_interaction_type(InteractionType.RANDOM):
            return self.modules.policy(td)

    def store(self, td: TensorDictBase) -> None:
        """Push the swarm transitions of one vectorised step into D1/D2 (lines 10–11).

        With a demonstrator (``loss.action.demo_coeff``) each UAV-step first gets a* for its state
        at t (``("agents", "expert_action")``; the demonstrator reads the env's state keys there).
        """
        if self.demonstrator is not None:
            with torch.no_grad():
                d = self.demonstrator
                td.set(K.EXPERT_ACTION, d.quantize(d.desired_rate(td)))
        self.replay.extend(td)

    # ------------------------------------------------------------------ learning
    def _step(self, optim: torch.optim.Optimizer) -> None:
        if self.trainer.grad_clip > 0:
            params = [p for g in optim.param_groups for p in g["params"]]
            torch.nn.utils.clip_grad_norm_(params, self.trainer.grad_clip)
        optim.step()

    @staticmethod
    def _check(losses: dict[str, torch.Tensor | float], update: int) -> None:
        for name, value in losses.items():
            value = float(value.detach()) if isinstance(value, torch.Tensor) else float(value)
            if not math.isfinite(value):
                raise NonFiniteLossError(
                    f"{name} is {value} at update {update}: training stopped; the last good "
                    "checkpoint is kept (lower the learning rates or enable grad_clip)"
                )

    def update(self, timer: Callable[[str], AbstractContextManager] | None = None) -> dict[str, float] | None:
        r"""One gradient update of Algorithm 1 (lines 13–19); ``None`` during warm-up.

        ``update_path="tensors"`` (default) samples plain-tensor batches and calls the losses'
        ``forward_tensors``; ``"tensordict"`` samples TensorDicts and calls the losses as
        TorchRL ``LossModule``\ s.  Same experiences, same mathematics (tested to float
        tolerance).  ``timer(name)`` (the learner benchmark's) wraps the parts ``sample``,
        ``eq17_20`` (forward and backward of Eq. 17–20), ``optim`` (clipping, the optimiser
        steps, the target update of line 15), ``eq22`` and ``other``.  The diagnostics are
        read back once per update, in one transfer, and checked for NaN/inf then (a
        non-finite loss raises :class:`NonFiniteLossError`; training stops without
        checkpointing that update).
        """
        if len(self.replay) < max(self.trainer.warmup_agent_steps, self.replay.batch_size):
            return None
        t = timer or _no_timer
        tensors = self.trainer.update_path == "tensors"
        self.action_loss.entropy_coeff = self.entropy_coeff()
        with t("sample"):
            batch = self.replay.sample_action_tensors() if tensors else self.replay.sample_action()
        with t("eq17_20"):
            out = self.action_loss.forward_tensors(batch) if tensors else self.action_loss(batch)
            self.optim_critic.zero_grad(set_to_none=True)
            self.optim_actor.zero_grad(set_to_none=True)
            (out["loss_qvalue"] + out["loss_actor"]).backward()  # disjoint parameters: δ is detached
        with t("optim"):
            self._step(self.optim_critic)
            self._step(self.optim_actor)
            self.target_updater.step()
        names = ["loss_qvalue", "loss_actor", "td_error_abs", "entropy"]
        names += [k for k in ("demo_nll", "demo_agreement") if k in out.keys()]
        values = [out[k].detach() for k in names]
        if self.comm_loss is not None:
            with t("sample"):
                cbatch = self.replay.sample_comm_tensors() if tensors else self.replay.sample_comm()
            with t("eq22"):
                comm = self.comm_loss.forward_tensors(cbatch) if tensors else self.comm_loss(cbatch)
                total = self.loss.comm.coeff * comm["loss_communication"]  # 1 = the paper
                if self.aux_loss is not None:
                    aux = self._aux(cbatch, comm.get("new_messages") if tensors else None)
                    total = total + self.loss.comm.message_aux.coeff * aux
                    names.append("loss_message_aux")
                    values.append(aux.detach())
                self.optim_comm.zero_grad(set_to_none=True)
                total.backward()
            with t("optim"):
                self._step(self.optim_comm)
            names.append("loss_communication")
            values.append(comm["loss_communication"].detach())
        with t("other"):
            result = dict(zip(names, torch.stack(values).tolist(), strict=True))  # one read-back
            self._check(
                {k: result[k] for k in ("loss_qvalue", "loss_actor", "loss_communication") if k in result},
                self.updates,
            )
            result["entropy_coeff"] = self.action_loss.entropy_coeff
            if self.demonstrator is not None:
                result["demo_coeff"] = self.action_loss.demo_coeff
            self.updates += 1
        return result

    def _aux(self, batch, messages: torch.Tensor | None) -> torch.Tensor:
        """L_aux on the D2 senders (``uavcomm.objectives.message_aux``), m_t shared with Eq. 22."""
        if messages is None:  # TensorDict path: recompute m_t = pi_c(o_t, c_t)
            return self.aux_loss.forward_tensordict(batch, self.comm_loss.new_messages(batch))
        return self.aux_loss(messages, *batch.obs.as_args(), sender_mask=batch.sender_mask)

    def _scheduled(self, start: float, final: float | None, decay_updates: int) -> float:
        """``start`` if ``final`` is None, else linear from ``start`` to ``final`` over
        ``decay_updates`` updates, then ``final`` (at the current update count)."""
        if final is None:
            return start
        return start + (final - start) * min(1.0, self.updates / decay_updates)

    def entropy_coeff(self) -> float:
        """Entropy bonus of the next update: constant, or linear to ``entropy_coeff_final``."""
        c = self.loss.action
        return self._scheduled(c.entropy_coeff, c.entropy_coeff_final, c.entropy_decay_updates)
