"""Learner throughput: complete Algorithm 1 updates (lines 13-19) against their compute floor.

:func:`run_learner_benchmark` builds a :class:`~uavcomm.training.learner.Learner` for the paper
scenario (Table 1), fills its replay with real transitions (the fresh policy acting on
``num_envs`` swarms, not timed), then times ``updates`` complete updates: sampling D1
and D2, Eq. 17-20 (forward and backward), the optimiser steps and the target update of
line 15, Eq. 22, and the bookkeeping.  Interleaved with the updates (one bound pass
after every update, so both see the same machine load) it times the **bound**: the
forward and backward of the same networks on the same rows with plain tensors that
were sampled once up front (no sampling, no loss algebra, no optimiser):

* Eq. 17-20 rows: pi_a and Q on the B_1 experiences at t (forward + backward), pi_a and
  Q^- on them at t+1 (forward, no gradient);
* Eq. 22 rows: pi_c on the sampled swarms' senders (forward + backward), the encoders of
  pi_a and Q on the receivers at t+1, their slot-variant aggregates and their heads on
  the R weighted (receiver, slot) rows (forward; the backward reaches pi_c only).

Printed figures (the CLI prints them as one JSON line): ``updates_per_s``,
``agent_samples_per_s`` (B_1 per update through Eq. 17-20), ``senders_per_s`` (B_2
through Eq. 22), ``ms_update`` and its parts ``ms_sample``, ``ms_eq17_20``, ``ms_eq22``,
``ms_optim``, ``ms_other`` (the remainder: the one read-back of the diagnostics),
``ms_bound``, ``bound_agent_samples_per_s`` (B_1 / bound time) and
``fraction_of_bound`` (bound time / update time).  Times are means over the timed
updates; ``ms_update_median`` and ``fraction_of_bound_paired_median`` (median over
iterations of bound / update, each pair timed back to back) are the load-robust versions.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from contextlib import contextmanager

import torch

PARTS = ("sample", "eq17_20", "eq22", "optim", "other")

#: the README main job's learner settings (uavcomm/conf/preset/quickstart.yaml), as TrainConfig keys
QUICKSTART = {
    "replay": {"batch_size": 512, "comm_batch_size": 128, "comm_sampling": "swarms"},
    "loss": {
        "action": {
            "target": "mode",
            "actor_objective": "expected",
            "entropy_coeff": 0.05,
            "target_update_interval": 1,
            "target_update_rate": 0.02,
        },
        "comm": {"score_baseline": True},
    },
    "trainer": {"lr_actor": 1e-3, "lr_comm": 1e-4},
}


def _merge(base: dict, over: dict) -> dict:
    """``base`` with ``over``'s entries, nested dicts merged key by key."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def build_learner(
    algorithm: str,
    num_envs: int,
    device: str,
    seed: int,
    scenario: dict | None = None,
    algorithm_overrides: dict | None = None,
    config: dict | None = None,
):
    """A Learner of ``algorithm`` on the paper scenario (``scenario`` overrides Table 1 fields,
    ``algorithm_overrides`` AlgorithmConfig fields, ``config`` nested TrainConfig entries such as
    ``{"replay": {"batch_size": 64}}``); returns ``(learner, env)``."""
    from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
    from uavcomm.modules import AlgorithmConfig, env_overrides
    from uavcomm.training.config import TrainConfig
    from uavcomm.training.learner import Learner

    alg = AlgorithmConfig.preset(algorithm, **(algorithm_overrides or {}))
    data = _merge(config or {}, {"trainer": {"num_envs": num_envs}})
    cfg = TrainConfig.from_dict({**data, "algorithm": alg, "device": device, "seed": seed})
    env_cfg = TrackingConfig(**{**TrackingConfig().__dict__, **(scenario or {}), **env_overrides(alg)})
    env = MultiTargetTrackingEnv(env_cfg, batch_size=(num_envs,), device=device, seed=seed)
    return Learner.from_config(cfg, env), env


def fill_replay(learner, env, steps: int) -> None:
    """``steps`` vectorised steps of the (fresh) policy into the learner's replay (not timed)."""
    from uavcomm.evaluation.episodes import run_steps

    run_steps(env, learner.act, steps, on_step=learner.store)


def _bound_pass(learner) -> Callable[[], None] | None:
    """The compute floor of one update (see the module docstring)."""
    replay = learner.replay
    m = learner.modules
    actor, critic = m.action_net, m.q_net
    target = learner.action_loss._target_qvalue_module()
    d1 = replay.sample_action_tensors()
    uses = actor.uses_messages

    def args(obs, received, mask):
        return obs.as_args() + ((received, mask) if uses else ())

    root = args(d1.obs, d1.received_messages, d1.received_mask)
    nxt = args(d1.next_obs, d1.next_received_messages, d1.next_received_mask)
    first = lambda o: o[0] if isinstance(o, tuple) else o  # noqa: E731
    comm = None
    if m.comm_net is not None:
        d2 = replay.sample_comm_tensors()
        k = learner.comm_loss
        with torch.no_grad():  # the weighted rows of this batch, prepared once
            from uavcomm.objectives.comm_terms import no_grad_params, slot_inputs

            x = slot_inputs(d2)
            m_probe = m.comm_net(*d2.obs.as_args(), d2.messages, d2.received_mask, d2.neighbours)
            rows = k._rows(x, m_probe, no_grad_params).rows
        comm = (d2, rows, no_grad_params)

    def run() -> None:
        out = first(actor(*root)).sum() + first(critic(*root)).sum()
        with torch.no_grad():
            first(actor(*nxt))
            first(target(*nxt))
        out.backward()
        if comm is not None:
            d2, rows, freeze = comm
            m_new = m.comm_net(*d2.obs.as_args(), d2.messages, d2.received_mask, d2.neighbours)
            total = m_new.new_zeros(())
            for net in (actor, critic):
                with freeze(net):
                    code = net.encode(*d2.next_obs.as_args())
                    agg = net.row_variant_aggregates(
                        d2.next_messages, m_new, d2.next_received_mask, d2.next_neighbours, rows
                    )
                    total = total + net.head(code[rows[:-1]], agg).sum()
            total.backward()
        for p in learner.modules.q_net.parameters():
            p.grad = None
        for net in (actor, m.comm_net):
            if net is not None:
                for p in net.parameters():
                    p.grad = None

    return run


def _time_updates(learner, updates: int, warmup: int, device: str) -> tuple[dict, list[float], list[float]]:
    """``warmup + updates`` learner updates (their parts timed by the learner's ``timer`` hook), each
    followed by one bound pass; the totals by part and the per-update times of both."""
    totals = dict.fromkeys(PARTS, 0.0)

    @contextmanager
    def timer(name: str):
        _sync(device)
        t0 = time.perf_counter()
        yield
        _sync(device)
        totals[name] += time.perf_counter() - t0

    bound = _bound_pass(learner)
    for _ in range(warmup):
        learner.update(timer=timer)
        bound()
    totals.update(dict.fromkeys(PARTS, 0.0))
    t_update, t_bound = [], []
    for _ in range(updates):
        _sync(device)
        t0 = time.perf_counter()
        if learner.update(timer=timer) is None:
            raise RuntimeError("the replay is still in warm-up: raise --fill-steps")
        _sync(device)
        t1 = time.perf_counter()
        bound()
        _sync(device)
        t2 = time.perf_counter()
        t_update.append(t1 - t0)
        t_bound.append(t2 - t1)
    return totals, t_update, t_bound


def run_learner_benchmark(
    algorithm: str = "att_message",
    batch_size: int = 512,
    comm_batch_size: int = 128,
    updates: int = 100,
    warmup_updates: int = 10,
    num_envs: int = 16,
    fill_steps: int = 200,
    device: str = "cpu",
    seed: int = 0,
    scenario: dict | None = None,
    gat_values: str = "message",
    algorithm_overrides: dict | None = None,
    config: dict | None = None,
) -> dict:
    """Time ``updates`` learner updates and their bound; see the module docstring.

    ``gat_values``: ``algorithm.gat_values`` (``"pair"``: per-link GAT values).
    ``algorithm_overrides``: more :class:`~uavcomm.modules.AlgorithmConfig` fields (e.g. the widths
    ``hidden_sizes``, ``gat_dim``), reported back under ``"algorithm_overrides"``.
    ``config``: nested TrainConfig entries over :data:`QUICKSTART` (``{"trainer": {...}}``).
    """
    batches = {"batch_size": batch_size, "comm_batch_size": comm_batch_size}
    settings = _merge(
        _merge(QUICKSTART, config or {}), {"replay": batches, "trainer": {"warmup_agent_steps": 0}}
    )
    alg_over = {"gat_values": gat_values, **(algorithm_overrides or {})}
    learner, env = build_learner(algorithm, num_envs, device, seed, scenario, alg_over, settings)
    fill_replay(learner, env, fill_steps)
    totals, t_update, t_bound = _time_updates(learner, updates, warmup_updates, device)
    ms_update = 1e3 * sum(t_update) / updates
    per_update = 1.0 / (sum(t_update) / updates)
    has_comm = learner.comm_loss is not None
    out = {
        "benchmark": "learner",
        "algorithm": algorithm,
        "gat_values": gat_values,
        "algorithm_overrides": dict(algorithm_overrides or {}),
        "batch_size": batch_size,
        "comm_batch_size": comm_batch_size if has_comm else 0,
        "updates": updates,
        "num_envs": num_envs,
        "n_uavs": env.n,
        "replay_agent_transitions": len(learner.replay),
        "device": device,
        "torch_threads": torch.get_num_threads(),
        "update_path": learner.trainer.update_path,
        "optimizer_impl": learner.trainer.optimizer_impl,
        "updates_per_s": round(per_update, 2),
        "agent_samples_per_s": round(per_update * batch_size, 1),
        "senders_per_s": round(per_update * comm_batch_size, 1) if has_comm else 0.0,
        "ms_update": round(ms_update, 3),
        "ms_update_median": round(1e3 * statistics.median(t_update), 3),
    }
    for name in PARTS:
        out[f"ms_{name}"] = round(1e3 * totals[name] / updates, 3)
    # whatever the timer did not cover (the call itself, warm-up checks)
    out["ms_other"] = round(ms_update - sum(out[f"ms_{n}"] for n in PARTS if n != "other"), 3)
    ms_bound = 1e3 * sum(t_bound) / updates
    out["ms_bound"] = round(ms_bound, 3)
    out["bound_agent_samples_per_s"] = round(batch_size / (ms_bound / 1e3), 1)
    out["fraction_of_bound"] = round(ms_bound / ms_update, 3)
    out["fraction_of_bound_paired_median"] = round(
        statistics.median(b / u for b, u in zip(t_bound, t_update, strict=True)), 3
    )
    return out


def add_arguments(p) -> None:
    """The ``learner`` sub-command's options (also used when run as a script)."""
    from uavcomm.data.replay import COMM_SAMPLING
    from uavcomm.modules.gat import GAT_VALUES
    from uavcomm.objectives.action import ACTOR_OBJECTIVES
    from uavcomm.objectives.action import TARGETS as TD_TARGETS
    from uavcomm.training.config import OPTIMIZER_IMPLS, UPDATE_PATHS

    p.add_argument("--algorithm", default="att_message")
    p.add_argument("--batch-size", type=int, default=512, help="B_1 (default: the quickstart preset's)")
    p.add_argument("--comm-batch-size", type=int, default=128, help="B_2")
    p.add_argument("--updates", type=int, default=100)
    p.add_argument("--warmup-updates", type=int, default=10)
    p.add_argument("--num-envs", type=int, default=16, help="swarms that fill the replay")
    p.add_argument("--fill-steps", type=int, default=200, help="vectorised steps that fill the replay")
    p.add_argument("--comm-sampling", default="swarms", choices=COMM_SAMPLING)
    p.add_argument("--td-target", default="mode", choices=TD_TARGETS)
    p.add_argument("--actor-objective", default="expected", choices=ACTOR_OBJECTIVES)
    p.add_argument("--update-path", default="tensors", choices=UPDATE_PATHS)
    p.add_argument("--optimizer-impl", default="fused", choices=OPTIMIZER_IMPLS)
    p.add_argument("--gat-values", default="message", choices=GAT_VALUES, help="algorithm.gat_values")
    p.add_argument(
        "--alg",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="an AlgorithmConfig field, YAML value; repeatable: --alg gat_dim=128 --alg 'hidden_sizes=[256]'",
    )
    p.add_argument("--n-uavs", type=int, default=None, help="scenario override (default Table 1: 10)")
    p.add_argument("--n-targets", type=int, default=None, help="scenario override (default Table 1: 10)")
    p.add_argument("--map-size", type=float, default=None, help="scenario override (default Table 1: 2000 m)")


def parse_algorithm_overrides(items: list[str]) -> dict:
    """``["gat_dim=128", "hidden_sizes=[256,256]"]`` -> AlgorithmConfig overrides (YAML values).

    Raises ``ValueError`` naming ``--alg`` and the item for a missing ``=`` or an unknown field.
    """
    import dataclasses

    import yaml

    from uavcomm.modules import AlgorithmConfig

    valid = {f.name for f in dataclasses.fields(AlgorithmConfig)}
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValueError(f"--alg {item!r}: expected FIELD=VALUE")
        if name not in valid:
            raise ValueError(f"--alg {item!r}: unknown algorithm field {name!r}; valid: {sorted(valid)}")
        out[name] = yaml.safe_load(value)
    return out


def from_args(args, device: str) -> dict:
    return run_learner_benchmark(
        algorithm=args.algorithm,
        batch_size=args.batch_size,
        comm_batch_size=args.comm_batch_size,
        updates=args.updates,
        warmup_updates=args.warmup_updates,
        num_envs=args.num_envs,
        fill_steps=args.fill_steps,
        device=device,
        seed=args.seed,
        config={
            "replay": {"comm_sampling": args.comm_sampling},
            "loss": {"action": {"target": args.td_target, "actor_objective": args.actor_objective}},
            "trainer": {
                "update_path": args.update_path,
                "optimizer_impl": args.optimizer_impl,
            },
        },
        gat_values=args.gat_values,
        algorithm_overrides=parse_algorithm_overrides(getattr(args, "alg", [])),
        scenario={
            k: v
            for k, v in (("n_uavs", args.n_uavs), ("n_targets", args.n_targets), ("map_size", args.map_size))
            if v is not None
        },
    )
