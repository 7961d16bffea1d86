"""Algorithm configuration: which of the four section-6.1 algorithms, and the network hyperparameters.

The four algorithms are one code path parameterised by three properties that
follow from ``name`` (the last can be overridden for ablations):

==============  ===================  ========================  ============
name            message m_t^i        aggregation of c_t^i      pi_c network
==============  ===================  ========================  ============
no_comm         none (msg_dim = 0)   none (Eq. 23)             no
local_commnet   pi_a hidden layer h  mean, Eq. 24-25           no
att_hidden      pi_a hidden layer h  GAT, Eq. 26               no
att_message     pi_c output, Eq. 15  GAT, Eq. 12-14 and 16     yes
==============  ===================  ========================  ============

For the hidden-layer baselines the message *is* the last hidden layer of
pi_a, so ``msg_dim == hidden_sizes[-1]``; the default ``hidden_sizes=[128, 100]``
makes it 100, the Table 2 message size, and the action networks of all four
algorithms identical in shape.  ``msg_dim=None`` and ``include_self=None`` mean
"the algorithm's default" (see :meth:`AlgorithmConfig.resolved_msg_dim`,
:meth:`AlgorithmConfig.resolved_include_self`).

The dataclass doubles as an OmegaConf/Hydra structured-config schema (checked
with omegaconf 2.3: ``int | None`` and ``list[int]`` fields are type-checked).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

__all__ = ["ALGORITHMS", "AlgorithmConfig", "env_msg_dim", "env_overrides"]

ALGORITHMS = ("no_comm", "local_commnet", "att_hidden", "att_message")
#: normalisation of pi_c's pre-activation (see AlgorithmConfig.message_norm; CommNet's ``norm``).
MESSAGE_NORMS = ("none", "layernorm")
AGGREGATORS = ("none", "mean", "gat")
LAYOUTS = ("sender", "received")
INTERACTIONS = ("random", "deterministic")

_DEFAULT_AGGREGATOR = {"no_comm": "none", "local_commnet": "mean", "att_hidden": "gat", "att_message": "gat"}
#: Eq. 24-25 average over the neighbours only; GAT keeps the own message as a source (open question).
_DEFAULT_INCLUDE_SELF = {"no_comm": True, "local_commnet": False, "att_hidden": True, "att_message": True}


@dataclass
class AlgorithmConfig:
    """Hyperparameters of one algorithm.  Defaults: Att-Message with Table 2's message dim 100.

    Network widths and activations are not given by the paper (see
    ``shared/notes/paper-open-questions.md``); the defaults are ours.
    """

    #: one of :data:`ALGORITHMS`.
    name: str = "att_message"
    #: d, message dimension. None: 100 for att_message (Table 2), hidden_sizes[-1] for the
    #: hidden-layer baselines, 0 for no_comm.  An explicit value must agree with these rules.
    msg_dim: int | None = None
    #: trunk widths of pi_a and pi_c after concatenating code and aggregate.
    hidden_sizes: list[int] = field(default_factory=lambda: [128, 100])
    #: activation of every hidden layer (see uavcomm.modules.layers.ACTIVATIONS).
    activation: str = "relu"
    #: observation encoder (see uavcomm.modules.encoders.ENCODERS).
    encoder: str = "deepset"
    #: per-target MLP widths of the encoder.
    encoder_hidden_sizes: list[int] = field(default_factory=lambda: [64, 64])
    #: e, width of the observation code.
    code_dim: int = 64
    #: h, output width of the GAT transform F.
    gat_dim: int = 64
    #: whether the UAV's own message is also an aggregation source; None: algorithm default
    #: (False for local_commnet, Eq. 25; True otherwise).
    include_self: bool | None = None
    #: divide the GAT scores by sqrt(gat_dim) (False = the paper's plain inner product, Eq. 12).
    scaled_attention: bool = False
    #: what a received message contributes to the GAT's weighted sum (Eq. 14), in pi_a, pi_c and
    #: Q: "message" (the paper: F(m_j)) or "pair" (beyond the paper: a feature of the link,
    #: ReLU(W_q F(m_i) + W_s F(m_j) + b), so a receiver can tell how far each sender is;
    #: uavcomm.modules.gat.GATAggregator).  Must be "message" without a GAT.
    gat_values: str = "message"
    #: squashing of the message: the pi_c output (att_message) or the published hidden layer
    #: (local_commnet, att_hidden): "tanh" (bounded in (-1, 1)) or "none".
    message_bound: str = "tanh"
    #: normalisation of pi_c's pre-activation before the bound (att_message only): "none" (the
    #: paper) or "layernorm" (a LayerNorm over the d components without learnable gain and bias, so
    #: every message has zero mean and unit variance over its components before the tanh and
    #: cannot saturate at the bound; adds no parameters).  Must be "none" for the other algorithms.
    message_norm: str = "none"
    #: b, quantised messages (att_message, beyond the paper): pi_c's tanh message is rounded to
    #: 2^b uniform levels in [-1, 1], straight-through gradient (uavcomm.modules.quantize).
    #: null: 32-bit floats.  One of null, 1, 2, 4, 8; see bits_per_uav_step().
    message_bits: int | None = None
    #: "sender": read ("agents","messages") + ("agents","neighbours"); "received": read
    #: ("agents","received_messages") (env.materialize_received=True, needed for message error).
    message_layout: str = "sender"
    #: aggregation override: None (from name), "none", "mean" or "gat".
    aggregator: str | None = None
    #: trunk widths of the critic Q.
    critic_hidden_sizes: list[int] = field(default_factory=lambda: [128, 128])
    #: centralised critic (beyond the paper, training only): Q also reads the privileged
    #: geometry of the neighbours within d_c (uavcomm.keys.PEERS; the env emits it with
    #: env.peers=true, set by uavcomm-train).  The policies pi_a and pi_c never see it.
    critic_peers: bool = False
    #: what pi_c says (att_message only): "learned" (Eq. 15, the paper) or "observation", a
    #: diagnostic: a fixed summary of the sender's own observation (modules.networks.
    #: observation_message), no pi_c learning (Eq. 22 is skipped): can receivers use good messages?
    message_source: str = "learned"
    #: append log(1 + number of neighbour messages received) to the aggregate of pi_a, pi_c and Q
    #: (beyond the paper; not for no_comm): the normalised attention / mean cannot count senders.
    received_count: bool = False
    #: h of the critic's own GAT; None: gat_dim.
    critic_gat_dim: int | None = None
    #: what the actor does outside a set_interaction_type block: "random" samples a ~ pi_a,
    #: "deterministic" takes the argmax.  Collectors set RANDOM themselves.
    default_interaction: str = "random"

    # ----------------------------------------------------------------- derived
    @property
    def aggregator_kind(self) -> str:
        """ "none", "mean" or "gat"."""
        return self.aggregator if self.aggregator is not None else _DEFAULT_AGGREGATOR[self.name]

    @property
    def has_communicator(self) -> bool:
        """Whether a separate pi_c network produces the message (att_message)."""
        return self.name == "att_message"

    @property
    def publishes_hidden(self) -> bool:
        """Whether pi_a's last hidden layer is the message (local_commnet, att_hidden)."""
        return self.name in ("local_commnet", "att_hidden")

    def resolved_msg_dim(self) -> int:
        """The message dimension the environment must be built with."""
        if self.name == "no_comm":
            rule = 0
        elif self.publishes_hidden:
            rule = int(self.hidden_sizes[-1])
        else:
            rule = 100 if self.msg_dim is None else int(self.msg_dim)
        if self.msg_dim is not None and int(self.msg_dim) != rule:
            why = {
                "no_comm": "no_comm sends no message",
                "local_commnet": "the message is pi_a's last hidden layer, hidden_sizes[-1]",
                "att_hidden": "the message is pi_a's last hidden layer, hidden_sizes[-1]",
            }[self.name]
            raise ValueError(f"algorithm.msg_dim={self.msg_dim} but {self.name} needs {rule} ({why})")
        return rule

    def bits_per_uav_step(self) -> int:
        """Bits one UAV broadcasts per step: ``d · message_bits``, or ``32 · d`` for float messages
        (0 for no_comm); :func:`uavcomm.modules.quantize.bits_per_step`."""
        from uavcomm.modules.quantize import bits_per_step

        return bits_per_step(self.resolved_msg_dim(), self.message_bits)

    def resolved_include_self(self) -> bool:
        return _DEFAULT_INCLUDE_SELF[self.name] if self.include_self is None else bool(self.include_self)

    def resolved_critic_gat_dim(self) -> int:
        return self.gat_dim if self.critic_gat_dim is None else int(self.critic_gat_dim)

    def resolved(self) -> AlgorithmConfig:
        """A copy with every ``None`` ("algorithm default") field replaced by its value (for logging)."""
        self.validate()
        return replace(
            self,
            msg_dim=self.resolved_msg_dim(),
            include_self=self.resolved_include_self(),
            aggregator=self.aggregator_kind,
            critic_gat_dim=self.resolved_critic_gat_dim(),
        )

    # -------------------------------------------------------------- validation
    def validate(self) -> AlgorithmConfig:
        """Raise ``ValueError`` naming the first invalid field (each field, then their combinations)."""
        self._check_fields()
        self._check_combinations()
        return self

    def _check_fields(self) -> None:
        if self.name not in ALGORITHMS:
            raise ValueError(f"algorithm.name must be one of {ALGORITHMS}, got {self.name!r}")
        for name in ("hidden_sizes", "encoder_hidden_sizes", "critic_hidden_sizes"):
            v = list(getattr(self, name))
            if not v or any(isinstance(x, bool) or not isinstance(x, int) or x < 1 for x in v):
                raise ValueError(f"algorithm.{name} must be a non-empty list of integers >= 1, got {v!r}")
        for name in ("code_dim", "gat_dim"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"algorithm.{name} must be an integer >= 1, got {v!r}")
        cg = self.critic_gat_dim
        if cg is not None and (isinstance(cg, bool) or not isinstance(cg, int) or cg < 1):
            raise ValueError(f"algorithm.critic_gat_dim must be None or an integer >= 1, got {cg!r}")
        if self.aggregator is not None and self.aggregator not in AGGREGATORS:
            raise ValueError(
                f"algorithm.aggregator must be None or one of {AGGREGATORS}, got {self.aggregator!r}"
            )
        from uavcomm.modules.encoders import ENCODERS
        from uavcomm.modules.gat import GAT_VALUES
        from uavcomm.modules.layers import ACTIVATIONS
        from uavcomm.modules.quantize import check_bits

        checks = (
            ("gat_values", GAT_VALUES),
            ("message_bound", ("tanh", "none")),
            ("message_norm", MESSAGE_NORMS),
            ("message_layout", LAYOUTS),
            ("default_interaction", INTERACTIONS),
        )
        for name, allowed in checks:
            if getattr(self, name) not in allowed:
                raise ValueError(f"algorithm.{name} must be one of {allowed}, got {getattr(self, name)!r}")
        check_bits(self.message_bits)
        if self.activation not in ACTIVATIONS:
            raise ValueError(
                f"algorithm.activation must be one of {sorted(ACTIVATIONS)}, got {self.activation!r}"
            )
        if self.encoder not in ENCODERS:
            raise ValueError(f"algorithm.encoder must be one of {sorted(ENCODERS)}, got {self.encoder!r}")
        for name in ("critic_peers", "received_count"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"algorithm.{name} must be true or false, got {getattr(self, name)!r}")
        if self.message_source not in ("learned", "observation"):
            raise ValueError(
                "algorithm.message_source must be one of ('learned', 'observation'), "
                f"got {self.message_source!r}"
            )

    def _check_combinations(self) -> None:
        if self.name == "no_comm" and self.aggregator_kind != "none":
            raise ValueError("algorithm.aggregator must be 'none' for no_comm (there are no messages)")
        if self.name != "no_comm" and self.aggregator_kind == "none":
            raise ValueError(f"algorithm.aggregator='none' is only valid for no_comm, not {self.name}")
        if self.gat_values != "message" and self.aggregator_kind != "gat":
            raise ValueError(
                f"algorithm.gat_values={self.gat_values!r} changes the GAT's Eq. 14; it must be "
                f"'message' for the {self.aggregator_kind!r} aggregator of {self.name}"
            )
        if self.message_norm != "none" and not self.has_communicator:
            raise ValueError(
                f"algorithm.message_norm={self.message_norm!r} normalises pi_c's message (att_message only); "
                f"it must be 'none' for {self.name}"
            )
        if self.message_bits is not None and not (
            self.has_communicator and self.message_bound == "tanh" and self.message_source == "learned"
        ):
            raise ValueError(
                f"algorithm.message_bits={self.message_bits} quantises pi_c's tanh message: it needs "
                f"name='att_message', message_bound='tanh' and message_source='learned' (got "
                f"{self.name!r}, {self.message_bound!r}, {self.message_source!r}); null for float messages"
            )
        if self.message_source != "learned" and not self.has_communicator:
            raise ValueError(f"algorithm.message_source={self.message_source!r} is for att_message only")
        if self.received_count and self.name == "no_comm":
            raise ValueError("algorithm.received_count=true needs messages: not valid for no_comm")
        if self.critic_peers and self.encoder != "deepset":
            raise ValueError(
                "algorithm.critic_peers=true needs algorithm.encoder='deepset' (the critic encodes the "
                f"targets and the peers as one set), got {self.encoder!r}"
            )
        d = self.resolved_msg_dim()
        if self.name == "att_message" and d < 1:
            raise ValueError(f"algorithm.msg_dim must be >= 1 for att_message, got {d}")

    # ------------------------------------------------------------ construction
    @classmethod
    def preset(cls, name: str, **overrides: Any) -> AlgorithmConfig:
        """The paper preset of ``name`` (as ``uavcomm/conf/algorithm/<name>.yaml``), with overrides."""
        return cls.from_any({"name": name, **overrides})

    @classmethod
    def from_any(cls, cfg: AlgorithmConfig | Mapping[str, Any]) -> AlgorithmConfig:
        """From an ``AlgorithmConfig``, a dict or an OmegaConf ``DictConfig``; unknown keys raise."""
        if isinstance(cfg, AlgorithmConfig):
            return cfg.validate()
        try:  # DictConfig -> plain containers, without importing omegaconf when it is not used
            from omegaconf import DictConfig, OmegaConf

            if isinstance(cfg, DictConfig):
                cfg = OmegaConf.to_container(cfg, resolve=True)  # type: ignore[assignment]
        except ImportError:  # pragma: no cover
            pass
        data = dict(cfg)
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown algorithm config key(s) {unknown}; valid keys: {sorted(known)}")
        for name in ("hidden_sizes", "encoder_hidden_sizes", "critic_hidden_sizes"):
            if name in data and data[name] is not None:
                data[name] = list(data[name])
        return cls(**data).validate()

    def to_dict(self) -> dict:
        return asdict(self)


def env_msg_dim(cfg: AlgorithmConfig | Mapping[str, Any]) -> int:
    """The ``msg_dim`` the environment (``TrackingConfig.msg_dim``) must use for this algorithm."""
    return AlgorithmConfig.from_any(cfg).resolved_msg_dim()


def env_overrides(cfg: AlgorithmConfig | Mapping[str, Any]) -> dict:
    """Environment config overrides the algorithm needs: ``msg_dim`` and, for the received
    layout, ``materialize_received=True``."""
    c = AlgorithmConfig.from_any(cfg)
    out: dict = {"msg_dim": c.resolved_msg_dim()}
    if c.message_layout == "received":
        out["materialize_received"] = True
    return out
