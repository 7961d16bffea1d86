"""Probes: how much of a set of quantities can be read off a set of feature vectors .

A *probe* is a small regression model from features ``x [N, D]`` (e.g. the messages a policy
broadcasts) to a quantity ``y [N, c]`` (e.g. the sender's position), fitted on training rows and
scored by R² on held-out rows: what a receiver *could* decode from the features, linearly
(:func:`fit_ridge`) or with one hidden layer (:func:`fit_mlp`).  Both are batched over ``Q``
quantities at once (:class:`ProbeTargets`: each quantity has its own width ``c_q <= C``, padded to
``C``, and its own valid rows, e.g. "the direction to the nearest target" only where a target is
in view); no Python loop over rows or quantities.

R² (:func:`r2_score`) is pooled over the ``c_q`` columns of a quantity (sklearn's
``multioutput="variance_weighted"``): ``1 - SSE / SST`` with ``SST`` around the mean of the
scored rows; 0 is "no better than the held-out mean", negative is worse.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import torch
from torch import Tensor

__all__ = [
    "DEFAULT_LAMBDAS",
    "MlpProbe",
    "ProbeTargets",
    "RidgeProbe",
    "fit_mlp",
    "fit_ridge",
    "r2_score",
    "standardize",
]

#: ridge penalties tried, relative to the row count (the features are standardised first).
DEFAULT_LAMBDAS = (1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0)


@dataclass
class ProbeTargets:
    """``Q`` quantities to probe, padded to a common width.

    Attributes:
        names: the ``Q`` quantity names.
        values: ``[Q, N, C]`` float; columns ``>= width[q]`` and invalid rows are zero.
        valid: ``[Q, N]`` bool, the rows where quantity ``q`` is defined.
        width: ``[Q]`` int64, the columns ``c_q`` of each quantity.
    """

    names: tuple[str, ...]
    values: Tensor
    valid: Tensor
    width: Tensor

    @classmethod
    def from_dict(cls, quantities: Mapping[str, tuple[Tensor, Tensor | None]]) -> ProbeTargets:
        """From ``name -> (y [N, c] or [N], valid [N] bool or None = every row)``."""
        if not quantities:
            raise ValueError("ProbeTargets needs at least one quantity")
        cols = {k: (y if y.dim() == 2 else y.unsqueeze(-1)) for k, (y, _) in quantities.items()}
        ns = {k: y.shape[0] for k, y in cols.items()}
        if len(set(ns.values())) != 1 or any(y.dim() != 2 for y in cols.values()):
            raise ValueError(f"every quantity must be [N, c] (or [N]) with one N, got rows {ns}")
        n = next(iter(ns.values()))
        width = max(y.shape[1] for y in cols.values())
        values = torch.zeros(len(cols), n, width, dtype=torch.float64)
        valid = torch.ones(len(cols), n, dtype=torch.bool)
        for q, (k, (_, v)) in enumerate(quantities.items()):
            values[q, :, : cols[k].shape[1]] = cols[k].double()
            if v is not None:
                if v.shape != (n,):
                    raise ValueError(f"valid mask of {k!r} must be [{n}], got {tuple(v.shape)}")
                valid[q] = v.bool()
        values = values * valid.unsqueeze(-1)
        w = torch.tensor([cols[k].shape[1] for k in cols], dtype=torch.int64)
        return cls(tuple(cols), values, valid, w)

    @property
    def col_mask(self) -> Tensor:
        """``[Q, C]`` bool, the real (unpadded) columns."""
        return torch.arange(self.values.shape[-1]) < self.width.unsqueeze(-1)

    def rows(self, index: Tensor) -> ProbeTargets:
        """The rows ``index`` (bool ``[N]`` or int64) of every quantity."""
        return ProbeTargets(self.names, self.values[:, index], self.valid[:, index], self.width)


def standardize(train: Tensor, *others: Tensor) -> list[Tensor]:
    """Centre and scale features ``[N, D]`` with the mean and std of ``train`` (float64).

    A constant feature (std below 1e-12) is only centred (divided by 1): it carries nothing.
    """
    x = train.double()
    mean, std = x.mean(0), x.std(0, correction=0)
    std = torch.where(std < 1e-12, torch.ones_like(std), std)
    return [(t.double() - mean) / std for t in (train, *others)]


def r2_score(pred: Tensor, targets: ProbeTargets) -> Tensor:
    """R² of ``pred [Q, N, C]`` (or ``[Q, L, N, C]``: L fits) on the valid rows, ``[Q]`` (``[Q, L]``).

    Pooled over the quantity's real columns; NaN where a quantity has no valid row or no variance.
    """
    extra = pred.dim() - 3
    w = (targets.valid.unsqueeze(-1) & targets.col_mask.unsqueeze(1)).double()  # [Q, N, C]
    y = targets.values
    for _ in range(extra):
        w, y = w.unsqueeze(1), y.unsqueeze(1)
    n = w.sum(-2).clamp_min(1.0)  # [Q, .., C]
    mean = (w * y).sum(-2, keepdim=True) / n.unsqueeze(-2)
    sst = (w * (y - mean) ** 2).sum((-2, -1))
    sse = (w * (pred.double() - y) ** 2).sum((-2, -1))
    r2 = 1.0 - sse / sst
    return torch.where(sst > 0, r2, torch.full_like(r2, float("nan")))


# ----------------------------------------------------------------------------- ridge
@dataclass
class RidgeProbe:
    """A linear probe per quantity: ``y = x @ weight[q] + bias[q]``.

    Attributes:
        weight: ``[Q, D, C]``; bias: ``[Q, C]``; lam: ``[Q]`` the penalty chosen (relative to N).
    """

    weight: Tensor
    bias: Tensor
    lam: Tensor

    def predict(self, x: Tensor) -> Tensor:
        """``x [N, D]`` -> ``[Q, N, C]``."""
        return torch.matmul(x.double(), self.weight) + self.bias.unsqueeze(1)


def _ridge_solve(x: Tensor, t: ProbeTargets, lambdas: Tensor) -> tuple[Tensor, Tensor]:
    """Closed-form ridge with unpenalised intercept, every quantity and penalty at once.

    ``x [N, D]`` float64, ``lambdas [Q, L]`` relative to each quantity's row count.  The Gram
    matrix ``X^T W_q X`` is formed once per distinct valid mask (usually two: every row, and the
    rows with a target in view) and eigendecomposed, so the L penalties cost one product each.
    Returns ``weight [Q, L, D, C]`` and ``bias [Q, L, C]``.
    """
    masks, inverse = torch.unique(t.valid, dim=0, return_inverse=True)  # [U, N], [Q]
    mu_u = masks.double()
    nu = mu_u.sum(-1).clamp_min(1.0)  # [U]
    mean_u = (mu_u @ x) / nu.unsqueeze(-1)  # [U, D]
    gram_u = torch.matmul(x.T.unsqueeze(0) * mu_u.unsqueeze(1), x) / nu.view(-1, 1, 1)
    cov_u = gram_u - mean_u.unsqueeze(-1) * mean_u.unsqueeze(-2)  # [U, D, D]
    evals_u, evecs_u = torch.linalg.eigh(cov_u)
    w = t.valid.double()  # [Q, N]
    n = w.sum(-1).clamp_min(1.0)  # [Q]
    mean_x = mean_u[inverse]  # [Q, D]
    mean_y = torch.einsum("qn,qnc->qc", w, t.values) / n.unsqueeze(-1)  # [Q, C]
    cross = torch.matmul(x.T, t.values * w.unsqueeze(-1)) / n.view(-1, 1, 1)  # [Q, D, C]
    cross = cross - mean_x.unsqueeze(-1) * mean_y.unsqueeze(-2)
    evals, evecs = evals_u[inverse].clamp_min(0.0), evecs_u[inverse]  # [Q, D], [Q, D, D]
    proj = torch.matmul(evecs.transpose(-1, -2), cross)  # [Q, D, C]
    scaled = proj.unsqueeze(1) / (evals.unsqueeze(1) + lambdas.unsqueeze(-1)).unsqueeze(-1)  # [Q, L, D, C]
    weight = torch.matmul(evecs.unsqueeze(1), scaled) * t.col_mask.view(-1, 1, 1, t.values.shape[-1])
    bias = mean_y.unsqueeze(1) - torch.matmul(mean_x.unsqueeze(1).unsqueeze(1), weight).squeeze(-2)
    return weight, bias * t.col_mask.unsqueeze(1)


def fit_ridge(
    x_fit: Tensor,
    t_fit: ProbeTargets,
    x_val: Tensor,
    t_val: ProbeTargets,
    lambdas: Sequence[float] = DEFAULT_LAMBDAS,
) -> RidgeProbe:
    """Ridge probes: the penalty of each quantity chosen by R² on ``(x_val, t_val)``, then refitted
    on the fit and validation rows together.  Features ``[N, D]`` (standardise them first)."""
    if not lambdas or any(lam <= 0 for lam in lambdas):
        raise ValueError(f"lambdas must be a non-empty list of positive penalties, got {list(lambdas)}")
    q = len(t_fit.names)
    grid = torch.tensor(list(lambdas), dtype=torch.float64).expand(q, -1)
    weight, bias = _ridge_solve(x_fit.double(), t_fit, grid)
    pred = torch.matmul(x_val.double(), weight) + bias.unsqueeze(-2)  # [Q, L, M, C]
    score = torch.nan_to_num(r2_score(pred, t_val), nan=-float("inf"))
    lam = grid.gather(1, score.argmax(1, keepdim=True))  # [Q, 1]
    x_all = torch.cat([x_fit.double(), x_val.double()])
    t_all = ProbeTargets(
        t_fit.names,
        torch.cat([t_fit.values, t_val.values], 1),
        torch.cat([t_fit.valid, t_val.valid], 1),
        t_fit.width,
    )
    weight, bias = _ridge_solve(x_all, t_all, lam)
    return RidgeProbe(weight[:, 0], bias[:, 0], lam[:, 0])


# ----------------------------------------------------------------------------- MLP
@dataclass
class MlpProbe:
    """``Q`` one-hidden-layer ReLU MLPs ``D -> H -> C`` trained side by side (targets standardised).

    Attributes:
        w1 ``[Q, D, H]``, b1 ``[Q, H]``, w2 ``[Q, H, C]``, b2 ``[Q, C]``; y_mean / y_std ``[Q, C]``.
    """

    w1: Tensor
    b1: Tensor
    w2: Tensor
    b2: Tensor
    y_mean: Tensor
    y_std: Tensor

    def forward_std(self, x: Tensor) -> Tensor:
        """``x [N, D]`` -> standardised predictions ``[Q, N, C]``."""
        h = torch.relu(torch.matmul(x, self.w1) + self.b1.unsqueeze(1))
        return torch.matmul(h, self.w2) + self.b2.unsqueeze(1)

    @torch.no_grad()
    def predict(self, x: Tensor) -> Tensor:
        """``x [N, D]`` -> ``[Q, N, C]`` in the targets' units."""
        out = self.forward_std(x.to(self.w1.dtype)).double()
        return out * self.y_std.unsqueeze(1) + self.y_mean.unsqueeze(1)


def fit_mlp(
    x: Tensor,
    t: ProbeTargets,
    *,
    hidden: int = 64,
    steps: int = 500,
    batch: int = 1024,
    lr: float = 3e-3,
    seed: int = 0,
) -> MlpProbe:
    """Train :class:`MlpProbe` on ``x [N, D]`` (standardised) with Adam, minibatches of ``batch`` rows.

    The loss is the masked mean squared error of the standardised targets, summed over the
    quantities (their parameters are separate, so each is trained on its own loss).  The
    initialisation (``nn.Linear``'s uniform ±1/√fan_in) and the minibatches come from a
    generator seeded with ``seed``; torch's global generator is not touched.
    """
    for name, v in (("hidden", hidden), ("steps", steps), ("batch", batch)):
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
    if not lr > 0:
        raise ValueError(f"lr must be > 0, got {lr!r}")
    g = torch.Generator().manual_seed(int(seed))
    q, n, c = t.values.shape
    d = x.shape[1]
    w = (t.valid.unsqueeze(-1) & t.col_mask.unsqueeze(1)).double()  # [Q, N, C]
    cnt = w.sum(1).clamp_min(1.0)
    y_mean = (w * t.values).sum(1) / cnt
    y_std = ((w * (t.values - y_mean.unsqueeze(1)) ** 2).sum(1) / cnt).sqrt()
    y_std = torch.where(y_std < 1e-12, torch.ones_like(y_std), y_std)
    y = ((t.values - y_mean.unsqueeze(1)) / y_std.unsqueeze(1) * w).float()
    wf, xf = w.float(), x.float()

    def uniform(*shape: int, fan_in: int) -> Tensor:
        bound = fan_in**-0.5
        return ((torch.rand(*shape, generator=g) * 2 - 1) * bound).requires_grad_(True)

    params = [uniform(q, d, hidden, fan_in=d), uniform(q, hidden, fan_in=d)]
    params += [uniform(q, hidden, c, fan_in=hidden), uniform(q, c, fan_in=hidden)]
    probe = MlpProbe(*params, y_mean=y_mean, y_std=y_std)
    opt = torch.optim.Adam(params, lr=lr)
    for _ in range(steps):
        idx = torch.randint(0, n, (min(batch, n),), generator=g)
        wb = wf[:, idx]
        err = (probe.forward_std(xf[idx]) - y[:, idx]) ** 2 * wb
        loss = (err.sum((1, 2)) / wb.sum((1, 2)).clamp_min(1.0)).sum()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
    for p in params:
        p.requires_grad_(False)
    return probe
