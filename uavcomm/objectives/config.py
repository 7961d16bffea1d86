"""Configs of the losses (the ``loss`` node of :class:`uavcomm.training.config.TrainConfig`).

Each field is named like the constructor argument it feeds; the allowed values are the loss
modules' own lists (``TARGETS``, ``ACTOR_OBJECTIVES``, ``NEXT_ACTIONS``, ``AUX_DECODERS``):

* :class:`ActionLossConfig` (``loss.action``): :class:`~uavcomm.objectives.ActionValueLoss`,
  Eq. 17-20, plus the entropy schedule the learner applies to its ``entropy_coeff``;
* :class:`CommLossConfig` (``loss.comm``): :class:`~uavcomm.objectives.CommunicationLoss`,
  Eq. 21-22, with ``message_aux`` (:class:`MessageAuxConfig`): the positive-signalling loss
  :class:`~uavcomm.objectives.MessageReconstructionLoss` and its weight.

The YAML twin is ``uavcomm/conf/loss/paper.yaml``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from uavcomm.evaluation.reference import REFERENCE_CONTROLLERS, ReferenceConfig
from uavcomm.objectives.action import ACTOR_OBJECTIVES, DEFAULT_TARGET_UPDATE_RATE, TARGETS
from uavcomm.objectives.communication import NEXT_ACTIONS
from uavcomm.objectives.message_aux import AUX_DECODERS
from uavcomm.utils.checks import boolean, choice, integer, number

__all__ = [
    "COMM_NEXT_ACTIONS",
    "DEMO_EXPERTS",
    "ActionLossConfig",
    "CommLossConfig",
    "LossConfig",
    "MessageAuxConfig",
]

#: ``loss.comm.next_action`` in training: the sources the replay's D2 batches can feed (the loss's
#: ``"rollout"`` needs ``[B, T]`` rollouts, not replayed swarm transitions).
COMM_NEXT_ACTIONS = tuple(a for a in NEXT_ACTIONS if a != "rollout")
#: ``loss.action.demo_expert``: the demonstrators (:class:`uavcomm.evaluation.reference.ReferenceController`
#: with and without its privileged neighbour positions, and with privileged target assignment).
DEMO_EXPERTS = REFERENCE_CONTROLLERS


@dataclass
class ActionLossConfig:
    """``ActionValueLoss(**kwargs())`` (Eq. 17-20).  Defaults: Table 2 and the paper."""

    #: discount γ (Table 2: 0.95).
    gamma: float = 0.95
    #: TD target: "sample" a' ~ π_a (Eq. 17), "expected" Σ π_a(a') Q⁻(a'), "mode" Q⁻(argmax π_a)
    #: (the value of the deterministic policy that is evaluated) or "max" max_a' Q⁻ (Q-learning).
    target: str = "sample"
    #: "td_error" (Eq. 20, the paper) or "expected" (all-actions policy gradient Σ_a π_a(a) Q(a)).
    actor_objective: str = "td_error"
    #: entropy bonus on π_a (0 = the paper).
    entropy_coeff: float = 0.0
    #: lr⁻ of the soft target update (Algorithm 1 line 15; not given by the paper) ...
    target_update_rate: float = DEFAULT_TARGET_UPDATE_RATE
    #: ... every this many updates (Table 2: 100).
    target_update_interval: int = 100
    #: if set, the learner moves ``entropy_coeff`` linearly to this value over
    #: ``entropy_decay_updates`` updates, then keeps it (None = constant).  A high-entropy π_a
    #: explores, but its argmax (the evaluated policy) is close to arbitrary where nothing is in view.
    entropy_coeff_final: float | None = None
    entropy_decay_updates: int = 10_000
    #: weight of the demonstration term -log π_a(a*|o, c) in π_a's loss, a* the action of
    #: ``demo_expert`` for the same state (0 = the paper: no such term; training only, π_a's
    #: inputs are unchanged).  Beyond the paper: a demonstration-regularised actor (DQfD/DAPG-style).
    demo_coeff: float = 0.0
    #: the demonstrator: "reference" (the hand-written controller with its privileged neighbour
    #: repulsion, 0.691 coverage) or "reference_local" (the same without neighbour information,
    #: 0.615).
    demo_expert: str = "reference"
    #: the demonstrator's weights (:class:`~uavcomm.evaluation.reference.ReferenceConfig`; the defaults
    #: are the reference controller every table reports).  ``repulsion_weight=2, tracking_repulsion=1``
    #: is the tuned one of ``studies/demonstrator/reference_tune.py`` (0.700 against 0.675 on held-out
    #: episodes).
    demo_params: ReferenceConfig = field(default_factory=ReferenceConfig)

    def kwargs(self) -> dict:
        """The constructor arguments of :class:`~uavcomm.objectives.ActionValueLoss`."""
        return {
            "gamma": self.gamma,
            "target": self.target,
            "actor_objective": self.actor_objective,
            "entropy_coeff": self.entropy_coeff,
            "demo_coeff": self.demo_coeff,
            "target_update_rate": self.target_update_rate,
            "target_update_interval": self.target_update_interval,
        }

    def validate(self, prefix: str = "loss.action") -> ActionLossConfig:
        number(f"{prefix}.gamma", self.gamma, 0.0, 1.0)
        choice(f"{prefix}.target", self.target, TARGETS)
        choice(f"{prefix}.actor_objective", self.actor_objective, ACTOR_OBJECTIVES)
        number(f"{prefix}.entropy_coeff", self.entropy_coeff, 0.0)
        number(f"{prefix}.target_update_rate", self.target_update_rate, 0.0, 1.0, low_open=True)
        integer(f"{prefix}.target_update_interval", self.target_update_interval, 1)
        number(f"{prefix}.entropy_coeff_final", self.entropy_coeff_final, 0.0, optional=True)
        integer(f"{prefix}.entropy_decay_updates", self.entropy_decay_updates, 1)
        number(f"{prefix}.demo_coeff", self.demo_coeff, 0.0)
        choice(f"{prefix}.demo_expert", self.demo_expert, DEMO_EXPERTS)
        self.demo_params.validate(f"{prefix}.demo_params")
        return self

    @property
    def uses_demo(self) -> bool:
        """Whether π_a's loss has a demonstration term (the learner labels a*)."""
        return self.demo_coeff > 0


@dataclass
class MessageAuxConfig:
    """The positive-signalling loss of π_c (``uavcomm.objectives.message_aux``; beyond the paper):
    a decoder must recover a summary s(o) of the sender's observation from its message."""

    #: its weight next to Eq. 22 (0 = the paper: no such loss); training only.
    coeff: float = 0.0
    #: ``MessageReconstructionLoss(decoder=...)``: "linear" (learned), "identity" (the message's first
    #: 11 components onto s(o), a fixed basis), "padded" (the whole message onto s(o) zero-padded) or
    #: "projected" ("padded" at any d: for d < 11 the message onto a fixed orthonormal projection of s(o)).
    decoder: str = "linear"

    def validate(self, prefix: str = "loss.comm.message_aux") -> MessageAuxConfig:
        number(f"{prefix}.coeff", self.coeff, 0.0)
        choice(f"{prefix}.decoder", self.decoder, AUX_DECODERS)
        return self


@dataclass
class CommLossConfig:
    """``CommunicationLoss(**kwargs())`` (Eq. 21-22, Att-Message only) and its auxiliary loss."""

    #: a_{t+1} in Eq. 22: "stored" (D2 as in Algorithm 1) or "sample" (drawn from π_a).
    next_action: str = "stored"
    #: subtract V = Σ π_a Q in Eq. 22's score term (an improvement; False = the paper).
    score_baseline: bool = False
    #: the weight of Eq. 22 in π_c's loss (1 = the paper).  0 is an ablation: π_c is then trained
    #: by ``message_aux`` alone (what it says is the grounded anchor, nothing learned from the
    #: receivers' decisions), or not at all when that is off too.
    coeff: float = 1.0
    message_aux: MessageAuxConfig = field(default_factory=MessageAuxConfig)

    def kwargs(self) -> dict:
        """The constructor arguments of :class:`~uavcomm.objectives.CommunicationLoss`."""
        return {"next_action": self.next_action, "score_baseline": self.score_baseline}

    def validate(self, prefix: str = "loss.comm") -> CommLossConfig:
        choice(f"{prefix}.next_action", self.next_action, COMM_NEXT_ACTIONS)
        boolean(f"{prefix}.score_baseline", self.score_baseline)
        number(f"{prefix}.coeff", self.coeff, 0.0)
        self.message_aux.validate(f"{prefix}.message_aux")
        return self


@dataclass
class LossConfig:
    """The two losses of section 5.2: ``action`` (Eq. 17-20) and ``comm`` (Eq. 21-22)."""

    action: ActionLossConfig = field(default_factory=ActionLossConfig)
    comm: CommLossConfig = field(default_factory=CommLossConfig)

    def validate(self) -> LossConfig:
        self.action.validate()
        self.comm.validate()
        return self
