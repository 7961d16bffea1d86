r"""Auxiliary message loss (beyond the paper, off by default): messages that describe the sender.

Trained pi_c's messages were found to be saturated constants: while no receiver listens, Eq. 22
gives a sender no reason to say anything, and while nothing is said there is nothing to
listen to (the cold start of learned communication).  A *positive-signalling* remedy
(in the spirit of Eccles et al., 2019) makes the message informative from the start: a
linear decoder D, trained jointly with pi_c, must recover a summary of the sender's own
observation from its message,

.. math::

    \mathcal{L}_{aux}(\theta_c, D) = \tfrac{1}{B_2} \textstyle\sum_i
        \lVert D(m_t^i) - s(o_t^i) \rVert^2, \qquad
    s(o) = \big[o_B,\ \tfrac{|T|}{K_T},\ \overline{o_T}\big]

(o_B; the fraction of target slots in view; the mean of the observed targets' features,
zero when none: :func:`uavcomm.modules.summary.observation_summary`), added to -J_c with weight
``loss.comm.message_aux.coeff``.  It is a training signal only: D is never used when acting, so execution
stays decentralised (a UAV still sends pi_c(o, c) and reads its received set).

``decoder`` (``loss.comm.message_aux.decoder``) chooses D:

* ``"linear"`` (default): a learned linear map, so s(o) must be linearly decodable from m, in
  any basis, and the basis may drift as pi_c trains;
* ``"identity"``: no parameters, D(m) = m[:11], so the first 11 components of the message are
  pulled onto s(o) itself, in a fixed basis, and the other d - 11 are left to Eq. 22 alone.
  Receivers were found to learn to use the fixed message s(o) (``message_source=
  observation``) but not a learned pi_c under the linear decoder; the identity decoder asks
  whether a learned pi_c whose target is stationary and grounded does as well;
* ``"padded"``: no parameters, the whole message is pulled onto s(o) zero-padded to d (the
  fixed diagnostic message, :func:`uavcomm.modules.summary.observation_message`): Eq. 22 then
  moves pi_c away from that grounded message only where it pays.  Use it with
  ``algorithm.message_norm=none``: a layer norm forces unit variance over the d components, so
  the message cannot be near a zero-padded s(o), and with ``"identity"`` it makes the d - 11
  free components large;
* ``"projected"``: ``"padded"`` for any d (the bandwidth sweep's short messages).  For d >= 11 it *is*
  ``"padded"``.  For d < 11 the message is pulled onto P s(o), with P a fixed ``[d, 11]`` matrix of
  orthonormal rows (the QR factor of a Gaussian drawn from a fixed seed, 0): the grounded anchor
  squeezed into d numbers, every row mixing all of s(o), so that a short message still starts out
  saying something about all of the sender's summary.  ``"padded"`` and ``"identity"`` need
  d >= 11 (the width of s(o)) and say so.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from torch import Tensor, nn

from uavcomm import keys as K
from uavcomm.modules.summary import observation_summary
from uavcomm.objectives.networks import get_key, read_module

__all__ = ["AUX_DECODERS", "MessageReconstructionLoss", "summary_projection"]

#: the decoders D of L_aux (``loss.comm.message_aux.decoder``).
AUX_DECODERS = ("linear", "identity", "padded", "projected")
#: seed of the fixed projection of the ``"projected"`` decoder for d < 11.
PROJECTION_SEED = 0

#: width of s(o) for o_B of 6 and o_T entries of 4.
SUMMARY_DIM = 6 + 1 + 4


class MessageReconstructionLoss(nn.Module):
    """``L_aux``: MSE of a decoder from the message to :func:`observation_summary`.

    Args:
        msg_dim: d, the message width.
        boundary_dim / target_dim: widths of o_B and one o_T entry.
        decoder: ``"linear"`` (learned), ``"identity"`` (the first entries of m), ``"padded"``
            (all of m against s(o) zero-padded) or ``"projected"`` (``"padded"``, or for d < 11
            m against P s(o)), see above.
        comm_network: optional pi_c TensorDictModule (``AlgorithmModules.communicator``): for
            :meth:`forward_tensordict`, which reads o_t at its observation keys (only the keys are
            kept, not the module).

    ``forward(messages [*B, n, d], boundary, targets, targets_mask) -> loss []``; the sender
    mask ``[*B, n]`` (optional) restricts the mean to the sampled senders.
    """

    #: the sampled senders of a D2 batch (a replay mark, which the modules do not know).
    sender_mask_key = K.SENDER_MASK

    def __init__(
        self,
        msg_dim: int,
        boundary_dim: int = 6,
        target_dim: int = 4,
        decoder: str = "linear",
        *,
        comm_network: TensorDictModuleBase | None = None,
    ) -> None:
        super().__init__()
        self._obs_keys = None if comm_network is None else read_module(comm_network, "comm_network")[1].obs
        if decoder not in AUX_DECODERS:
            raise ValueError(f"decoder must be one of {AUX_DECODERS}, got {decoder!r}")
        self.summary_dim = boundary_dim + 1 + target_dim
        if decoder in ("identity", "padded") and msg_dim < self.summary_dim:
            raise ValueError(
                f"decoder={decoder!r} needs algorithm.msg_dim >= {self.summary_dim} "
                f"(the width of s(o)), got {msg_dim}"
            )
        if decoder == "projected" and msg_dim < self.summary_dim:
            self.register_buffer(
                "projection", summary_projection(msg_dim, self.summary_dim), persistent=False
            )
        else:
            self.projection = None
            if decoder == "projected":
                decoder = "padded"  # d >= 11: the same loss, bit for bit
        self.decoder_kind = decoder
        self.decoder = nn.Linear(msg_dim, self.summary_dim) if decoder == "linear" else None

    def decode(self, messages: Tensor) -> Tensor:
        """D(m): ``[*B, n, d] -> [*B, n, 11]``."""
        if self.decoder is None:
            return messages[..., : self.summary_dim]
        return self.decoder(messages)

    def forward(
        self,
        messages: Tensor,
        boundary: Tensor,
        targets: Tensor,
        targets_mask: Tensor,
        sender_mask: Tensor | None = None,
    ) -> Tensor:
        target = observation_summary(boundary, targets, targets_mask)
        if self.projection is not None:  # "projected", d < 11: m against P s(o)
            err = (messages - target @ self.projection.t()).pow(2).sum(-1)
        elif self.decoder_kind == "padded":
            err = (messages[..., : self.summary_dim] - target).pow(2).sum(-1)
            err = err + messages[..., self.summary_dim :].pow(2).sum(-1)  # [*B, n]
        else:
            err = (self.decode(messages) - target).pow(2).sum(-1)  # [*B, n]
        if sender_mask is None:
            return err.mean()
        w = sender_mask.to(err.dtype)
        return (err * w).sum() / w.sum().clamp_min(1.0)

    def extra_repr(self) -> str:
        return f"decoder={self.decoder_kind!r}" + ("" if self.projection is None else ", projected")

    def forward_tensordict(self, tensordict: TensorDictBase, messages: Tensor) -> Tensor:
        """L_aux of ``messages [*B, n, d]`` sent from the observation of a TensorDict batch (a D2
        sample): o_t at pi_c's observation keys, the senders at :attr:`sender_mask_key` (optional)."""
        if self._obs_keys is None:
            raise ValueError("forward_tensordict needs the comm_network the loss reads the keys of")
        names = ("o_B", "o_T", "the target mask")
        obs = [get_key(tensordict, k, name) for k, name in zip(self._obs_keys, names, strict=True)]
        return self(messages, *obs, sender_mask=tensordict.get(self.sender_mask_key, None))


def summary_projection(msg_dim: int, summary_dim: int = SUMMARY_DIM) -> Tensor:
    """The fixed ``[d, 11]`` projection of the ``"projected"`` decoder: orthonormal rows (d < 11),
    the transposed QR factor of a ``[11, d]`` Gaussian from :data:`PROJECTION_SEED`; the same on
    every machine and device (drawn on the CPU in float64)."""
    if not 1 <= msg_dim < summary_dim:
        raise ValueError(f"the projection needs 1 <= msg_dim < {summary_dim}, got {msg_dim}")
    g = torch.Generator().manual_seed(PROJECTION_SEED)
    q, _ = torch.linalg.qr(torch.randn(summary_dim, msg_dim, generator=g, dtype=torch.float64))
    return q.t().contiguous().float()
