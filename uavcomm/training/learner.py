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
stored inputs (section 6.1).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from contextlib import AbstractContextManager, nullcontext
from dataclasses import asdict
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, set_interaction_type

from uavcomm import keys as K
from uavcomm.data import SwarmReplayBuffer
from uavcomm.data.config import ReplayConfig
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.evaluation.reference import ReferenceController
from uavcomm.formats.checkpoint import size_hint
from uavcomm.formats.replay_snapshot import ReplaySnapshots
from uavcomm.modules import AlgorithmConfig, AlgorithmModules, build_algorithm
from uavcomm.objectives import ActionValueLoss, CommunicationLoss, MessageReconstructionLoss
from uavcomm.objectives.config import LossConfig
from uavcomm.training.config import LR_SCHEDULES, OPTIMIZER_IMPLS, TrainConfig, TrainerConfig


def make_adam(params: Iterable[torch.nn.Parameter], lr: float, impl: str = "fused") -> torch.optim.Adam:
    """``torch.optim.Adam`` with the implementation ``impl`` (same update rule for all three)."""
    if impl not in OPTIMIZER_IMPLS:
        raise ValueError(f"trainer.optimizer_impl must be one of {OPTIMIZER_IMPLS}, got {impl!r}")
    kwargs = {"fused": True} if impl == "fused" else {"foreach": impl == "foreach"}
    return torch.optim.Adam(params, lr=lr, **kwargs)


def lr_scale(schedule: str, progress: float, final_fraction: float) -> float:
    """The multiplier of every learning rate at ``progress`` = finished episodes / episodes
    (``trainer.lr_schedule``; clipped to [0, 1], so a run that goes past its budget stays at the end):

    * ``"constant"``: 1 (the paper's fixed rates);
    * ``"linear"``: 1 − (1 − f)·p, from 1 at p = 0 to f = ``final_fraction`` at p = 1;
    * ``"cosine"``: f + (1 − f)·(1 + cos πp)/2, the same end points, flat at both ends.
    """
    if schedule not in LR_SCHEDULES:
        raise ValueError(f"trainer.lr_schedule must be one of {LR_SCHEDULES}, got {schedule!r}")
    if schedule == "constant":
        return 1.0
    p = min(max(float(progress), 0.0), 1.0)
    if schedule == "linear":
        return 1.0 - (1.0 - final_fraction) * p
    return final_fraction + (1.0 - final_fraction) * 0.5 * (1.0 + math.cos(math.pi * p))


def _no_timer(name: str) -> AbstractContextManager:
    return nullcontext()


class NonFiniteLossError(RuntimeError):
    """A loss became NaN or infinite; training stops and keeps the last good checkpoint."""


class Learner:
    """Networks, losses, optimisers and replay of one training run.

    Args:
        env: the (batched) environment, for the sizes.
        algorithm, loss, replay, trainer, seed, device: the components of a
            :class:`~uavcomm.training.config.TrainConfig` (the model; ``loss.action`` /
            ``loss.comm`` feed the two losses; the replay's arguments; optimisers, warm-up, update
            path, EMA, replay snapshots); :meth:`from_config` takes the whole config.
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
        m = self.modules
        self.action_loss = ActionValueLoss(m.actor, m.qvalue, **loss.action.kwargs())
        self.target_updater = self.action_loss.make_target_updater()
        self.comm_loss = (
            CommunicationLoss(m.communicator, m.actor, m.qvalue, **loss.comm.kwargs())
            if m.comm_net is not None and algorithm.message_source == "learned"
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
        self.replay = SwarmReplayBuffer(
            replay.capacity,
            n_agents=env.n,
            batch_size=replay.batch_size,
            comm_batch_size=replay.resolved_comm_batch_size,
            comm_sampling=replay.comm_sampling,
            comm_require_next_action=self.comm_loss is not None and loss.comm.next_action == "stored",
            device=dev,
            seed=seed,
            store_peers=algorithm.critic_peers,
            n_step=replay.n_step,
            gamma=loss.action.gamma,
            # a message delay delivers m_{t-k} at t+1 and m_t at t+1+k (data/replay.py)
            message_delay=env.cfg.msg_delay if env.cfg.msg_dim > 0 else 0,
            # message error in training: the replay keeps the corrupted links and replays the noise
            message_error_std=(
                env.cfg.msg_noise_std if env.cfg.msg_error_prob > 0 and env.cfg.msg_dim > 0 else None
            ),
            extra_keys=(K.EXPERT_ACTION,) if loss.action.uses_demo else (),
        )
        #: loss.action.demo_coeff: the demonstrator that labels every stored UAV-step with a*
        self.demonstrator: ReferenceController | None = None
        if loss.action.uses_demo:
            self.demonstrator = ReferenceController.named(
                loss.action.demo_expert, env.cfg, loss.action.demo_params
            ).to(dev)
        self.updates = 0
        #: the replay's snapshots in the run directory (the checkpoint's replay segments)
        self.snapshots = ReplaySnapshots(self.replay, enabled=trainer.checkpoint_replay, device=device)
        # optional EMA copy of the policy networks (trainer.policy_ema): evaluated and exported
        self.ema_modules: AlgorithmModules | None = None
        if trainer.policy_ema is not None:
            self.ema_modules = build_algorithm(algorithm, **dims, device=dev, seed=seed)
            for net in self._policy_nets(self.ema_modules):
                net.requires_grad_(False)
            self._sync_ema(1.0)
        #: trainer.select_best: the best policy so far (``offer_best``), None before the first
        self.best: dict | None = None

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

    @staticmethod
    def _policy_nets(m: AlgorithmModules) -> list[torch.nn.Module]:
        return [m.action_net] + ([m.comm_net] if m.comm_net is not None else [])

    @torch.no_grad()
    def _sync_ema(self, weight: float) -> None:
        """φ̄ ← (1 − weight)·φ̄ + weight·φ for the policy networks (weight 1 copies)."""
        for ema, net in zip(
            self._policy_nets(self.ema_modules), self._policy_nets(self.modules), strict=True
        ):
            ema_params, params = list(ema.parameters()), list(net.parameters())
            torch._foreach_lerp_(ema_params, params, weight)
            for b_ema, b in zip(ema.buffers(), net.buffers(), strict=True):
                b_ema.copy_(b)

    @torch.no_grad()
    def offer_best(self, coverage: float, episode: int) -> bool:
        """``trainer.select_best``: keep the evaluated policy's weights if ``coverage`` (its
        validation coverage after ``episode`` episodes) beats the best so far; True if kept."""
        if self.best is not None and coverage <= self.best["coverage"]:
            return False
        m = self.ema_modules or self.modules
        self.best = {
            "coverage": float(coverage),
            "episode": int(episode),
            "action_net": {k: v.detach().clone() for k, v in m.action_net.state_dict().items()},
            "comm_net": {}
            if m.comm_net is None
            else {k: v.detach().clone() for k, v in m.comm_net.state_dict().items()},
        }
        return True

    def use_best(self) -> dict | None:
        """Load the kept best weights into the evaluated policy (at the end of training; the
        trained weights stay in the checkpoint); returns ``{"episode", "coverage"}`` or None."""
        if self.best is None:
            return None
        m = self.ema_modules or self.modules
        m.action_net.load_state_dict(self.best["action_net"])
        if m.comm_net is not None:
            m.comm_net.load_state_dict(self.best["comm_net"])
        return {"episode": self.best["episode"], "coverage": self.best["coverage"]}

    @property
    def eval_policy(self):
        """The policy that is evaluated and exported: the EMA copy when ``policy_ema`` is set."""
        return (self.ema_modules or self.modules).policy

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
        self.action_loss.demo_coeff = self.demo_coeff()
        with t("sample"):
            batch = self.replay.sample_action_tensors() if tensors else self.replay.sample_action()
        with t("eq17_20"):
            out = self.action_loss.forward_tensors(batch) if tensors else self.action_loss(batch)
            self.optim_critic.zero_grad(set_to_none=True)
            self.optim_actor.zero_grad(set_to_none=True)
            # trainer.policy_freeze_updates: only Q learns at first (pi_a and pi_c are held)
            frozen = self.updates < self.trainer.policy_freeze_updates
            loss = out["loss_qvalue"] if frozen else out["loss_qvalue"] + out["loss_actor"]
            loss.backward()  # disjoint parameters: δ is detached
        with t("optim"):
            self._step(self.optim_critic)
            if not frozen:
                self._step(self.optim_actor)
            self.target_updater.step()
        names = ["loss_qvalue", "loss_actor", "td_error_abs", "entropy"]
        names += [k for k in ("demo_nll", "demo_agreement", "demo_kept") if k in out.keys()]
        values = [out[k].detach() for k in names]
        if self.comm_loss is not None and not frozen:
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
            if self.ema_modules is not None:
                self._sync_ema(1.0 - self.trainer.policy_ema)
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

    def demo_coeff(self) -> float:
        """The demonstration term's weight at the next update: constant, or linear to ``demo_coeff_final``."""
        c = self.loss.action
        return self._scheduled(c.demo_coeff, c.demo_coeff_final, c.demo_decay_updates)

    # ------------------------------------------------------------------ state
    def state_dict(self) -> dict:
        """Everything but the replay contents (see :meth:`save_replay`)."""
        m = self.modules
        return {
            "action_net": m.action_net.state_dict(),
            "comm_net": m.comm_net.state_dict() if m.comm_net is not None else {},
            "q_net": m.q_net.state_dict(),
            "action_loss": self.action_loss.state_dict(),
            "target_updater": self.target_updater.state_dict(),
            "optim_critic": self.optim_critic.state_dict(),
            "optim_actor": self.optim_actor.state_dict(),
            "optim_comm": self.optim_comm.state_dict() if self.optim_comm is not None else {},
            "message_aux": self.aux_loss.state_dict() if self.aux_loss is not None else {},
            "replay_rng": self.replay.sampler_state_dict(),
            "updates": self.updates,
            "policy_ema": {}
            if self.ema_modules is None
            else {
                "action_net": self.ema_modules.action_net.state_dict(),
                "comm_net": self.ema_modules.comm_net.state_dict()
                if self.ema_modules.comm_net is not None
                else {},
            },
            "policy_best": {} if self.best is None else dict(self.best),
        }

    def load_state_dict(
        self,
        state: dict,
        run_dir: str | Path | None = None,
        replay: dict | None = None,
        source: str = "checkpoint",
    ) -> None:
        """Restore :meth:`state_dict`; with ``run_dir`` also the replay (``replay``: the checkpoint's
        ``"replay"`` entry, see :meth:`save_replay`; ``None``: an older checkpoint's ``replay/``).

        Raises:
            ValueError: weights or optimiser state that do not fit the networks built from the
                config, naming ``source`` (the file), the network and the offending entry.
        """
        load = self._load_part
        self._load_networks(state, source)
        self.replay.load_sampler_state_dict(state["replay_rng"])
        self.updates = int(state["updates"])
        if self.ema_modules is not None:
            ema = state.get("policy_ema") or {}
            if "action_net" not in ema:
                raise ValueError("policy_ema is set but the checkpoint holds no EMA weights")
            load(self.ema_modules.action_net, ema["action_net"], "policy_ema.action_net", source)
            if self.ema_modules.comm_net is not None:
                load(self.ema_modules.comm_net, ema["comm_net"], "policy_ema.comm_net", source)
        best = state.get("policy_best") or {}
        self.best = None
        if "action_net" in best:  # validated here: loaded into a scratch copy of the networks
            scratch = self.ema_modules or self.modules
            keep = [{k: v.clone() for k, v in net.state_dict().items()} for net in self._policy_nets(scratch)]
            load(scratch.action_net, best["action_net"], "policy_best.action_net", source)
            if scratch.comm_net is not None:
                load(scratch.comm_net, best["comm_net"], "policy_best.comm_net", source)
            for net, sd in zip(self._policy_nets(scratch), keep, strict=True):
                net.load_state_dict(sd)
            self.best = dict(best)
        if run_dir is not None:
            self.load_replay(run_dir, replay)

    def _load_networks(self, state: dict, source: str) -> None:
        """The networks and optimisers of :meth:`state_dict`: π_a, π_c, Q, the target networks,
        the optimiser states and the positive-signalling decoder (shared by a resume and by
        ``trainer.init_from``)."""
        m = self.modules
        load = self._load_part
        load(m.action_net, state["action_net"], "action_net", source)
        if m.comm_net is not None:
            load(m.comm_net, state["comm_net"], "comm_net", source)
        load(m.q_net, state["q_net"], "q_net", source)
        load(self.action_loss, state["action_loss"], "action_loss", source)
        self.target_updater.load_state_dict(state["target_updater"])
        load(self.optim_critic, state["optim_critic"], "optim_critic", source)
        load(self.optim_actor, state["optim_actor"], "optim_actor", source)
        if self.optim_comm is not None:
            load(self.optim_comm, state["optim_comm"], "optim_comm", source)
        if self.aux_loss is not None:  # a decoder missing from the checkpoint fails here, named
            load(self.aux_loss, state["message_aux"], "message_aux", source)

    def set_lr_scale(self, scale: float) -> None:
        """Set every optimiser's learning rate to its ``trainer.lr_*`` times ``scale``
        (:func:`lr_scale`; the loop calls it at the start of every episode)."""
        for optim, lr in (
            (self.optim_critic, self.trainer.lr_critic),
            (self.optim_actor, self.trainer.lr_actor),
            (self.optim_comm, self.trainer.lr_comm),
        ):
            if optim is not None:
                for group in optim.param_groups:
                    group["lr"] = lr * scale

    def init_from_state(self, state: dict, source: str = "checkpoint") -> None:
        """``trainer.init_from``: start from another run's networks (:meth:`state_dict` of its
        checkpoint): π_a, π_c, Q, the target networks, the positive-signalling decoder and the
        optimiser moments.  The replay, its sampler's random stream, the update counter and a
        selected best policy are not taken: this is a new run that starts from those weights.

        Raises:
            ValueError: weights that do not fit the networks built from this run's config.
        """
        self._load_networks(state, source)
        # this run's learning rates, not the checkpoint's (the optimiser state carries its own)
        self.set_lr_scale(1.0)
        if self.ema_modules is not None:
            self._sync_ema(1.0)
        self.best = None

    def init_policy_state(self, policy: dict, source: str = "policy file") -> None:
        """``trainer.init_policy``: load π_a's (and π_c's) weights of a policy file (its
        ``action_net`` / ``comm_net`` entries); Q, the optimisers and the replay stay fresh.

        Raises:
            ValueError: weights that do not fit the networks built from this run's config.
        """
        m = self.modules
        self._load_part(m.action_net, policy["action_net"], "action_net", source)
        if m.comm_net is not None:
            self._load_part(m.comm_net, policy.get("comm_net") or {}, "comm_net", source)
        if self.ema_modules is not None:
            self._sync_ema(1.0)
        self.best = None

    def _load_part(self, part, state: dict, label: str, source: str) -> None:
        """``part.load_state_dict(state)``; a mismatch becomes a ValueError naming file, network, entry."""
        try:
            part.load_state_dict(state)
        except (RuntimeError, ValueError, KeyError) as e:
            lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
            detail = " ".join(lines[1:] if len(lines) > 1 else lines)
            configs = {"algorithm": asdict(self.algorithm.resolved()), "env": asdict(self.env_cfg)}
            raise ValueError(
                f"{source}: the '{label}' state does not fit the network/optimiser built from its config "
                f"(algorithm {self.algorithm.name!r}; the weights were written by another version of "
                f"uavcomm or edited): {detail[:600]}{size_hint(str(e), configs)}"
            ) from e

    # ------------------------------------------------------------------ replay snapshots
    @property
    def replay_restored(self) -> bool | None:
        """Whether the last :meth:`load_replay` rebuilt the replay from a snapshot (None: never loaded)."""
        return self.snapshots.restored

    def save_replay(self, run_dir: str | Path) -> dict | None:
        """:meth:`ReplaySnapshots.save`: the new segment, and the manifest for ``checkpoint.pt``."""
        return self.snapshots.save(run_dir)

    def prune_replay(self, run_dir: str | Path, manifest: dict | None) -> None:
        """:meth:`ReplaySnapshots.prune`: delete what the committed checkpoint does not need."""
        self.snapshots.prune(run_dir, manifest)

    def load_replay(self, run_dir: str | Path, manifest: dict | None = None) -> None:
        """:meth:`ReplaySnapshots.load`: rebuild the replay from the segments ``manifest`` names."""
        self.snapshots.load(run_dir, manifest)
