"""What Algorithm 1's learner keeps and restores (:class:`LearnerState`, a base of
:class:`~uavcomm.training.learner.Learner`): its :meth:`~LearnerState.state_dict` for
``checkpoint.pt``, a resume's :meth:`~LearnerState.load_state_dict`, the fine-tuning start
(``trainer.init_from``), the learning rates (:meth:`~LearnerState.reset_learning_rates`) and the
replay's snapshots in the run directory (:class:`~uavcomm.formats.replay_snapshot.ReplaySnapshots`).
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

from uavcomm.formats.checkpoint import size_hint

__all__ = ["LearnerState"]


class LearnerState:
    """The state methods of :class:`~uavcomm.training.learner.Learner` (its networks, losses,
    optimisers, replay and counters are built there)."""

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
        self._load_networks(state, source)
        self.replay.load_sampler_state_dict(state["replay_rng"])
        self.updates = int(state["updates"])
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

    def init_from_state(self, state: dict, source: str = "checkpoint") -> None:
        """``trainer.init_from``: start from another run's networks (:meth:`state_dict` of its
        checkpoint): π_a, π_c, Q, the target networks, the positive-signalling decoder and the
        optimiser moments.  The replay, its sampler's random stream and the update counter
        are not taken: this is a new run that starts from those weights.

        Raises:
            ValueError: weights that do not fit the networks built from this run's config.
        """
        self._load_networks(state, source)
        # this run's learning rates, not the checkpoint's (the optimiser state carries its own)
        self.reset_learning_rates()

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

    def reset_learning_rates(self) -> None:
        """Set every optimiser's learning rate to its ``trainer.lr_*`` (loaded optimiser state carries
        the rates of the run that wrote it)."""
        for optim, lr in (
            (self.optim_critic, self.trainer.lr_critic),
            (self.optim_actor, self.trainer.lr_actor),
            (self.optim_comm, self.trainer.lr_comm),
        ):
            if optim is not None:
                for group in optim.param_groups:
                    group["lr"] = lr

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
