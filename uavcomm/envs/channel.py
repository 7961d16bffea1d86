"""The message channel of section 5.1 with the failures of section 6.5.

At step t each UAV i receives c_t^i = {m_{t-1}^i, m_{t-1}^j | j ∈ N_t^i}: its
own previous message (slot 0, never lost) and the previous messages of its
current single-hop neighbours.  Two failure models act independently on every
directed neighbour link and every step, drawn from the channel's own seeded
generator so that they never perturb the world's random stream:

* **message loss** with probability ``loss_prob``: the message does not
  arrive; the link is masked out of ``received_mask`` (never zero-filled).
* **message error** with probability ``error_prob``: the message arrives but
  is replaced by Gaussian noise ``N(0, noise_std²)`` in every dimension.  Only
  links that were not lost can be in error.

Without error the channel only produces a mask: the message tensor itself is
shared in sender layout ``[*B, n, d]``, so a 100-dim message costs no
``[*B, n, K, d]`` copy.  With ``materialize`` the received set is gathered to
``[*B, n, K, d]`` (the only way to carry per-link noise).
"""

from __future__ import annotations

import torch

from uavcomm.envs.config import check_probability


class MessageChannel:
    """Delivers messages along the neighbour graph, with optional failures.

    Args:
        loss_prob: probability p that a neighbour link loses its message.
        error_prob: probability p that a neighbour link delivers noise.
        noise_std: standard deviation of the replacement noise.
        materialize: also return the received messages ``[Bf, n, K, d]``.
        generator: the channel's own ``torch.Generator``.
    """

    def __init__(
        self,
        loss_prob: float,
        error_prob: float,
        noise_std: float,
        materialize: bool,
        generator: torch.Generator,
    ) -> None:
        self.materialize = materialize
        self.noise_std = noise_std
        self.generator = generator
        self.loss_prob = 0.0
        self.error_prob = 0.0
        self.set_failure(loss_prob=loss_prob, error_prob=error_prob)

    def set_failure(self, loss_prob: float | None = None, error_prob: float | None = None) -> None:
        """Change the failure probabilities (e.g. at evaluation time)."""
        if loss_prob is not None:
            check_probability("msg_loss_prob", loss_prob)
            self.loss_prob = float(loss_prob)
        if error_prob is not None:
            check_probability("msg_error_prob", error_prob)
            if error_prob > 0 and not self.materialize:
                raise ValueError(
                    "env.msg_error_prob > 0 needs env.materialize_received=True "
                    "(erroneous messages are delivered through ('agents', 'received_messages'))"
                )
            self.error_prob = float(error_prob)

    def _draw(self, shape: torch.Size, prob: float, device: torch.device) -> torch.Tensor:
        u = torch.rand(shape, generator=self.generator, device=device)
        hit = u < prob
        hit[..., 0] = False  # the UAV's own message is never lost or corrupted
        return hit

    def deliver(
        self,
        messages: torch.Tensor,
        neighbours: torch.Tensor,
        neighbours_mask: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Apply the channel.

        Args:
            messages: ``[Bf, n, d]`` messages sent at the previous step.
            neighbours: ``[Bf, n, K]`` sender index of each slot.
            neighbours_mask: ``[Bf, n, K]`` the graph.

        Returns:
            ``received_mask [Bf, n, K]`` and, when materialising,
            ``received_messages [Bf, n, K, d]`` (else None).
        """
        received = neighbours_mask
        if self.loss_prob > 0:
            received = received & ~self._draw(neighbours_mask.shape, self.loss_prob, neighbours_mask.device)
        if not self.materialize:
            return received, None
        bf, n, k = neighbours.shape
        d = messages.shape[-1]
        base = (torch.arange(bf, device=messages.device) * n).view(bf, 1, 1)
        rec = messages.reshape(bf * n, d)[(neighbours + base).reshape(-1)].reshape(bf, n, k, d)
        if self.error_prob > 0 and d > 0:
            corrupted = self._draw(neighbours_mask.shape, self.error_prob, messages.device) & received
            noise = torch.randn(rec.shape, generator=self.generator, device=rec.device, dtype=rec.dtype)
            rec = torch.where(corrupted.unsqueeze(-1), noise * self.noise_std, rec)
        rec = rec * received.unsqueeze(-1).to(rec.dtype)  # padding and lost slots carry zeros
        return received, rec
