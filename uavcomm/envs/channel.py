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

**Message delay** (``msg_delay`` k >= 0, beyond the paper; :class:`DelayLine`): what UAV j
broadcasts at step t arrives k steps late, so c_t^i holds m_{t-1-k}^j on every link (k = 0:
the paper's m_{t-1}).  The delay acts on the broadcast, so the sender layout ``[*B, n, d]``
stays one message per sender: slot 0 (the UAV's own message) is delayed too, and the
materialised received set is the same as the sender layout's (both layouts give one number).
Messages "sent" before the episode began are zeros, as the reset message of k = 0: the first
k + 1 observations of an episode (the reset one included) carry zero messages, per env on a
partial reset.  Loss and error act on the delivered (delayed) message, drawn at the step it
arrives along the current graph N_t^i, from the same channel stream as without delay (a
delayed and an undelayed env with one seed lose the same links).
"""

from __future__ import annotations

import torch

from uavcomm.envs.config import check_delay, check_probability

__all__ = ["DelayLine", "MessageChannel"]


class DelayLine:
    """The broadcasts in flight: a ring of the last k messages sent and not yet delivered.

    With the message delivered this step, these are the last k + 1 broadcasts.  The ring
    ``pending [Bf, k, n, d]`` lives in the env state (so partial resets zero it per env with the
    rest of the state); only the write position ``head`` (shared by every env, which all step
    together) lives here.  Slot ``head`` holds the oldest broadcast, m_{t-k}; k = 0 keeps no ring.

    Args:
        delay: k, steps a message spends in flight (``env.msg_delay``), ``>= 0``.
    """

    def __init__(self, delay: int) -> None:
        check_delay(delay)
        self.delay = int(delay)
        self.head = 0

    def initial(self, bf: int, n: int, d: int, device: torch.device) -> torch.Tensor | None:
        """The empty ring ``[Bf, k, n, d]`` of zeros (nothing sent before t = 0); None for k = 0."""
        if self.delay == 0:
            return None
        return torch.zeros(bf, self.delay, n, d, device=device)

    def latest(self, pending: torch.Tensor) -> torch.Tensor:
        """The most recent broadcast in flight ``[Bf, n, d]`` (k >= 1)."""
        return pending[:, (self.head - 1) % self.delay]

    def push(self, pending: torch.Tensor | None, sent: torch.Tensor) -> torch.Tensor:
        """Send ``sent [Bf, n, d]`` (m_t) and return the broadcast delivered with it, m_{t-k}.

        Batched over envs and UAVs: two ``[Bf, n, d]`` copies per step, whatever k.
        ``pending`` is updated in place; the returned tensor is a copy (never a view of it).
        """
        if self.delay == 0 or pending is None:
            return sent
        delivered = pending[:, self.head].clone()
        pending[:, self.head] = sent
        self.head = (self.head + 1) % self.delay
        return delivered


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
    ) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
        """Apply the channel.

        Args:
            messages: ``[Bf, n, d]`` messages sent at the previous step.
            neighbours: ``[Bf, n, K]`` sender index of each slot.
            neighbours_mask: ``[Bf, n, K]`` the graph.

        Returns:
            ``received_mask [Bf, n, K]`` and, when materialising,
            ``received_messages [Bf, n, K, d]`` and ``received_error [Bf, n, K]`` (the received
            links that delivered noise; all False without error) (else None, None).
        """
        received = neighbours_mask
        if self.loss_prob > 0:
            received = received & ~self._draw(neighbours_mask.shape, self.loss_prob, neighbours_mask.device)
        if not self.materialize:
            return received, None, None
        bf, n, k = neighbours.shape
        d = messages.shape[-1]
        base = (torch.arange(bf, device=messages.device) * n).view(bf, 1, 1)
        rec = messages.reshape(bf * n, d)[(neighbours + base).reshape(-1)].reshape(bf, n, k, d)
        corrupted = torch.zeros_like(received)
        if self.error_prob > 0 and d > 0:
            corrupted = self._draw(neighbours_mask.shape, self.error_prob, messages.device) & received
            noise = torch.randn(rec.shape, generator=self.generator, device=rec.device, dtype=rec.dtype)
            rec = torch.where(corrupted.unsqueeze(-1), noise * self.noise_std, rec)
        rec = rec * received.unsqueeze(-1).to(rec.dtype)  # padding and lost slots carry zeros
        return received, rec, corrupted
