"""Question: what do the messages say?  Probes from a policy's broadcast messages to the sender's state.

    python studies/message_probe/probe.py att_message_s0 att_hidden_s2 --episodes 32 --out DIR

The paper leaves "the interpretability of the message" open.  For each policy, on the scenario
it was trained on (its policy file's env config, :meth:`LoadedPolicy.env_overrides` included, e.g.
``boundary_obs_range``), ``settings.episodes`` seeded episodes are rolled out and at every step
each UAV's broadcast message ``("agents","message")`` ``[*B, n, d]`` (π_c's output, Eq. 15, for
Att-Message; π_a's last hidden layer, Eq. 24/26, for Local-CommNet and Att-Hidden) is stored with
the sender's state at the same step (:func:`sender_state`, the quantities of :data:`QUANTITIES`).

The episodes are split **by episode**: the last ``test_fraction`` are held out; of the rest, the
last ``val_fraction`` choose the ridge penalty.  A linear probe (closed-form ridge,
:func:`probe_fits.fit_ridge`) and a one-hidden-layer MLP probe (Adam, fixed seed,
:func:`~probe_fits.fit_mlp`) per quantity are fitted on the training episodes and
scored by R² on the held-out ones.  Two controls give the floor: **random** messages (standard
normal, the same shape) and **shuffled** messages (the policy's own messages, permuted over rows:
the same distribution, the pairing with the state broken).  The count of targets in view is scored
as a regression by R² like the rest (it is ordinal and mostly 0, where a classification accuracy
would be dominated by the majority class).

Outputs: ``message_probe.csv`` (one row per policy × source × quantity × probe) and
``message_probe.md`` (one table per algorithm: rows = quantity, columns = R² per policy).
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
from probe_fits import ProbeTargets, fit_mlp, fit_ridge, r2_score, standardize
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, set_interaction_type
from torch import Tensor

from uavcomm import keys as K
from uavcomm.diagnostics import message_stats
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.evaluation.episodes import run_steps
from uavcomm.evaluation.experiments.runner import chunk_seed, plan_chunks
from uavcomm.evaluation.experiments.settings import EvalSettings, load_policies
from uavcomm.evaluation.experiments.stats import write_csv
from uavcomm.evaluation.loaded_policy import LoadedPolicy
from uavcomm.utils.files import atomic_write_text

__all__ = ["QUANTITIES", "ProbeSettings", "format_probe_tables", "record_messages", "run_message_probe"]

#: the probed state quantities (rows of the table) and their labels.
QUANTITIES = {
    "position": "position (x, y)",
    "heading": "heading (sin, cos)",
    "targets_in_view": "targets in view (count)",
    "target_bearing": "nearest target, bearing in own frame (sin, cos)*",
    "target_direction": "nearest target, world direction (sin, cos)*",
    "neighbour_distance": "distance to nearest UAV",
}
FIELDS = ("policy", "algorithm", "source", "quantity", "probe", "r2", "lam", "n_train", "n_test")


@dataclass
class ProbeSettings:
    """How the probes are fitted (the ``--test-fraction``, ... options)."""

    #: fraction of the episodes held out for the R² (the last ones).
    test_fraction: float = 0.25
    #: fraction of the training episodes that choose the ridge penalty.
    val_fraction: float = 0.2
    #: width of the MLP probe's hidden layer.
    hidden: int = 64
    #: Adam steps of the MLP probe.
    steps: int = 500
    #: rows per Adam step.
    batch: int = 1024
    #: Adam learning rate.
    lr: float = 3e-3

    def validate(self) -> ProbeSettings:
        for name in ("test_fraction", "val_fraction"):
            v = getattr(self, name)
            if not 0.0 < v < 1.0:
                raise ValueError(f"--{name.replace('_', '-')} must be in (0, 1), got {v!r}")
        for name in ("hidden", "steps", "batch"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"--{name} must be an integer >= 1, got {v!r}")
        if not self.lr > 0:
            raise ValueError(f"--lr must be > 0, got {self.lr!r}")
        return self

    def split(self, episodes: int) -> tuple[int, int]:
        """``(fit, val)`` episode counts; the remaining ``episodes - fit - val`` are held out."""
        test = max(1, round(episodes * self.test_fraction))
        val = max(1, round((episodes - test) * self.val_fraction))
        fit = episodes - test - val
        if fit < 1:
            raise ValueError(
                f"episodes={episodes} is too few to split into fit/validation/test episodes "
                f"(test_fraction={self.test_fraction}, val_fraction={self.val_fraction}); use >= 3"
            )
        return fit, val


def sender_state(td: TensorDictBase, cfg: TrackingConfig) -> dict[str, tuple[Tensor, Tensor | None]]:
    """The sender's state at one step, from the env's ``("state", ...)`` and info: ``name -> (y, valid)``.

    ``y`` is ``[*B, n, c]``, ``valid`` ``[*B, n]`` bool (None: every UAV).  Position in metres,
    heading ψ as (sin ψ, cos ψ), the count of targets within d_o (``N_TRACKED``, every target, not
    only the K_T observed slots), the nearest target's bearing β − ψ in the UAV's heading frame and
    its world direction β (sin, cos; only where a target is in view) and the distance to the
    nearest other UAV.
    """
    if cfg.n_uavs < 2:
        raise ValueError(f"message probes need n_uavs >= 2 (nearest-neighbour distance), got {cfg.n_uavs}")
    pos, psi = td.get(K.UAV_POS), td.get(K.UAV_HEADING)  # [*B, n, 2], [*B, n]
    tpos = td.get(K.TARGET_POS)  # [*B, m, 2]
    count = td.get(K.N_TRACKED).squeeze(-1)  # [*B, n]
    rel = tpos.unsqueeze(-3) - pos.unsqueeze(-2)  # [*B, n, m, 2]
    nearest = rel.norm(dim=-1).argmin(-1, keepdim=True)  # [*B, n, 1]
    d = rel.gather(-2, nearest.unsqueeze(-1).expand(*nearest.shape, 2)).squeeze(-2)  # [*B, n, 2]
    beta = torch.atan2(d[..., 1], d[..., 0])
    seen = count > 0  # the nearest target is the one in view when any is
    apart = torch.cdist(pos, pos)
    apart = apart + torch.diag_embed(torch.full(apart.shape[:-1], math.inf, dtype=apart.dtype))
    return {
        "position": (pos, None),
        "heading": (torch.stack([psi.sin(), psi.cos()], -1), None),
        "targets_in_view": (count.unsqueeze(-1), None),
        "target_bearing": (torch.stack([(beta - psi).sin(), (beta - psi).cos()], -1), seen),
        "target_direction": (torch.stack([beta.sin(), beta.cos()], -1), seen),
        "neighbour_distance": (apart.amin(-1, keepdim=True), None),
    }


@torch.no_grad()
def record_messages(
    policy: LoadedPolicy, settings: EvalSettings
) -> tuple[Tensor, dict[str, tuple[Tensor, Tensor | None]], Tensor]:
    """Roll ``policy`` out on its training scenario; every UAV-step's message and sender state.

    Returns ``(messages [N, d], state name -> (y [N, c], valid [N] | None), episode [N] int64)``
    with ``N = episodes · max_steps · n`` rows ordered by episode.  Chunked and seeded like the
    other experiments (:func:`~uavcomm.evaluation.experiments.runner.plan_chunks`, :func:`chunk_seed`).
    """
    if policy.kind != "network" or policy.env is None or policy.env.msg_dim < 1 or policy.algorithm is None:
        raise ValueError(f"message_probe needs a trained policy that sends messages, got {policy.name!r}")
    if policy.algorithm.resolved_msg_dim() < 1:
        raise ValueError(f"policy {policy.name!r} ({policy.algorithm.name}) sends no message")
    fields = {**asdict(policy.env), **policy.env_overrides(), "max_steps": settings.max_steps}
    n = int(fields["n_uavs"])
    mode = InteractionType.DETERMINISTIC if settings.deterministic else InteractionType.RANDOM
    msgs: list[Tensor] = []
    states: dict[str, list[Tensor]] = {k: [] for k in QUANTITIES}
    masks: dict[str, list[Tensor]] = {}
    for c, size in enumerate(plan_chunks(settings.episodes, n, settings.max_agents_per_batch)):
        seed = chunk_seed(settings.seed, c)
        env = MultiTargetTrackingEnv(batch_size=(size,), device=settings.device, seed=seed, **fields)
        act = policy.make_policy(env, seed=seed)
        devices = [] if torch.device(settings.device).type == "cpu" else [torch.device(settings.device)]
        with torch.random.fork_rng(devices=devices), set_interaction_type(mode):
            torch.manual_seed(seed)
            steps_m, steps_s = [], []

            def record(
                step: TensorDictBase, steps_m: list = steps_m, steps_s: list = steps_s, cfg=env.cfg
            ) -> None:
                # the root of the step: the state at t and the message m_t sent from it
                steps_m.append(step.get(K.MESSAGE).detach().cpu())
                state = sender_state(step, cfg)
                steps_s.append({k: (y.cpu(), None if v is None else v.cpu()) for k, (y, v) in state.items()})

            run_steps(env, act, settings.max_steps, on_step=record)  # from env.reset()
        msgs.append(torch.stack(steps_m, 1).flatten(0, 2))  # [size, T, n, d] -> rows by episode
        for k in QUANTITIES:
            states[k].append(torch.stack([s[k][0] for s in steps_s], 1).flatten(0, 2))
            if steps_s[0][k][1] is not None:
                masks.setdefault(k, []).append(torch.stack([s[k][1] for s in steps_s], 1).flatten())
    episode = torch.arange(settings.episodes).repeat_interleave(settings.max_steps * n)
    state = {k: (torch.cat(states[k]), torch.cat(masks[k]) if k in masks else None) for k in QUANTITIES}
    return torch.cat(msgs), state, episode


def _probe(x: Tensor, t: ProbeTargets, episode: Tensor, probe: ProbeSettings, seed: int) -> dict[str, Any]:
    """Linear and MLP R² ``[Q]`` on the held-out episodes for features ``x [N, D]``."""
    n_ep = int(episode.max()) + 1
    n_fit, n_val = probe.split(n_ep)
    fit, val = episode < n_fit, (episode >= n_fit) & (episode < n_fit + n_val)
    train, test = episode < n_fit + n_val, episode >= n_fit + n_val
    xf, xv, xt = standardize(x[fit], x[val], x[test])
    t_test = t.rows(test)
    ridge = fit_ridge(xf, t.rows(fit), xv, t.rows(val))
    xtr, xte = standardize(x[train], x[test])
    mlp = fit_mlp(
        xtr, t.rows(train), hidden=probe.hidden, steps=probe.steps, batch=probe.batch, lr=probe.lr, seed=seed
    )
    return {
        "linear": r2_score(ridge.predict(xt), t_test),
        "mlp": r2_score(mlp.predict(xte), t_test),
        "lam": ridge.lam,
        "n_train": t.valid[:, train].sum(-1),
        "n_test": t_test.valid.sum(-1),
    }


def run_message_probe(
    policies: Sequence[str | LoadedPolicy],
    out_dir: str | os.PathLike,
    *,
    settings: EvalSettings,
    probe: ProbeSettings | None = None,
    base_dir: str | os.PathLike | None = None,
) -> list[dict[str, Any]]:
    """Probe every policy's messages (and the two controls); write the CSV and markdown, return the rows."""
    probe = (probe or ProbeSettings()).validate()
    settings = settings.validate()
    probe.split(settings.episodes)  # fail on too few episodes before any rollout
    loaded = load_policies(policies, settings.device, base_dir)
    rows: list[dict[str, Any]] = []
    notes: dict[str, str] = {}
    for p in loaded:
        msgs, state, episode = record_messages(p, settings)
        t = ProbeTargets.from_dict(state)
        st = message_stats(msgs)
        notes[p.name] = f"saturation {st['saturation']:.3f}, per-dimension std {st['dim_std']:.3f}"
        g = torch.Generator().manual_seed(int(settings.seed))
        sources = {
            "messages": msgs,
            "random": torch.randn(msgs.shape, generator=g, dtype=torch.float64),
            "shuffled": msgs[torch.randperm(msgs.shape[0], generator=g)],
        }
        for source, x in sources.items():
            res = _probe(x, t, episode, probe, settings.seed)
            for q, name in enumerate(t.names):
                for kind in ("linear", "mlp"):
                    rows.append(
                        {
                            "policy": p.name,
                            "algorithm": p.algorithm.name,
                            "source": source,
                            "quantity": name,
                            "probe": kind,
                            "r2": float(res[kind][q]),
                            "lam": float(res["lam"][q]) if kind == "linear" else "",
                            "n_train": int(res["n_train"][q]),
                            "n_test": int(res["n_test"][q]),
                        }
                    )
    out = Path(out_dir)
    write_csv(out / "message_probe.csv", rows, FIELDS)
    atomic_write_text(out / "message_probe.md", format_probe_tables(rows, notes))
    return rows


def format_probe_tables(rows: Sequence[dict[str, Any]], notes: dict[str, str] | None = None) -> str:
    """One markdown table per algorithm: rows = quantity; per policy the linear and MLP R² of its
    messages, then the random and shuffled floors as ``linear / MLP``."""
    r2 = {(r["policy"], r["source"], r["quantity"], r["probe"]): float(r["r2"]) for r in rows}
    algos: dict[str, list[str]] = {}
    for r in rows:
        if r["policy"] not in algos.setdefault(r["algorithm"], []):
            algos[r["algorithm"]].append(r["policy"])
    lines: list[str] = []
    for algo, pols in algos.items():
        lines += [f"### {algo}", ""]
        head = ["quantity"]
        for p in pols:
            head += [f"`{p}` linear", f"`{p}` MLP", "random lin / MLP", "shuffled lin / MLP"]
        lines += ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
        for q, label in QUANTITIES.items():
            cells = [label]
            for p in pols:
                cells += [f"{r2[(p, 'messages', q, k)]:.3f}" for k in ("linear", "mlp")]
                cells += [
                    f"{r2[(p, s, q, 'linear')]:.3f} / {r2[(p, s, q, 'mlp')]:.3f}"
                    for s in ("random", "shuffled")
                ]
            lines.append("| " + " | ".join(cells) + " |")
        for p in pols:
            if notes and p in notes:
                lines.append(f"\n`{p}` messages: {notes[p]}.")
        lines.append("")
    lines.append("\\* only the UAV-steps with at least one target in view.")
    return "\n".join(lines) + "\n"


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(
        description="Linear and MLP probes from the messages to the sender's state.", allow_abbrev=False
    )
    ap.add_argument("policies", nargs="+", help="policy names, files or run directories that send messages")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--episodes", type=int, default=32)
    ap.add_argument("--max-steps", type=int, default=200)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--device", default="cpu")
    defaults = ProbeSettings()
    for name, value in asdict(defaults).items():
        ap.add_argument(f"--{name.replace('_', '-')}", type=type(value), default=value)
    args = ap.parse_args(argv)
    probe = ProbeSettings(**{k: getattr(args, k) for k in asdict(defaults)})
    settings = EvalSettings(
        episodes=args.episodes, max_steps=args.max_steps, seed=args.seed, device=args.device
    )
    run_message_probe(args.policies, args.out, settings=settings, probe=probe)


if __name__ == "__main__":
    main()
