"""The episode loop, the random policy and the metrics of Eq. 27–30 per episode.

:func:`run_steps` is the one episode loop of the project: act, ``env.step_and_maybe_reset``
(``env.step`` + ``step_mdp`` + reset of the truncated swarms), hand the step to a callback.
Training collection (:mod:`uavcomm.training.loop`), evaluation (:func:`run_episodes`), random
rollouts (:mod:`uavcomm.rollout`), rendering (:mod:`uavcomm.evaluation.render`) and the
benchmarks (:mod:`uavcomm.benchmark`) all step the env through it.

A policy is any TensorDict callable that writes ``("agents","action")`` (and
``("agents","message")`` when the env has messages); ``None`` means uniformly random actions
and messages (:class:`RandomPolicy`).  By default evaluation actions are deterministic (argmax
of π_a), as in the paper's tests.  :func:`channel_gap` evaluates a policy with and without the
neighbours' messages (is the channel in use?).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, set_interaction_type

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.modules.td_modules import action_temperature, check_temperature

METRIC_NAMES = tuple(key[-1] for key in K.METRIC_KEYS)

Policy = Callable[[TensorDictBase], TensorDictBase]


def run_steps(
    env: MultiTargetTrackingEnv,
    act: Policy,
    steps: int,
    *,
    td: TensorDictBase | None = None,
    on_step: Callable[[TensorDictBase], None] | None = None,
    interaction: InteractionType | None = None,
) -> TensorDictBase:
    """The episode loop: ``steps`` vectorised steps of ``env`` driven by ``act``.

    Each step is ``td = act(td)``; ``step, td = env.step_and_maybe_reset(td)``;
    ``on_step(step)``.  A swarm whose episode is truncated (after ``max_steps``) is reset by
    ``step_and_maybe_reset``, so ``steps`` may cover several episodes.

    Args:
        env: the env, batch ``[*B]`` swarms of ``n`` UAVs.
        act: writes ``("agents","action")`` ``[*B, n]`` (and the message ``[*B, n, msg_dim]``).
        steps: how many vectorised steps (each is ``B`` env steps); 0 returns ``td``.
        td: the root TensorDict to start from; ``None``: ``env.reset()``.
        on_step: called with each step's TensorDict (the root with the action, and
            ``"next"``: state, reward, metrics) before it is discarded, e.g. to read
            ``("next", *metric)`` or to store the transition.
        interaction: each ``act`` runs under ``set_interaction_type(interaction)``
            (``DETERMINISTIC``: argmax of π_a; ``RANDOM``: sampled); ``None`` leaves it to ``act``.

    Returns:
        The root TensorDict to continue from (the state after the last step).
    """
    if steps < 0:
        raise ValueError(f"steps must be >= 0, got {steps}")
    if td is None:
        td = env.reset()
    for _ in range(steps):
        if interaction is None:
            td = act(td)
        else:
            with set_interaction_type(interaction):
                td = act(td)
        step, td = env.step_and_maybe_reset(td)
        if on_step is not None:
            on_step(step)
    return td


class RandomPolicy:
    """Uniformly random heading levels ``[*B, n]`` and messages ``[*B, n, msg_dim]`` in [-1, 1].

    Args:
        env: the env it drives (batch ``[*B]``, ``n`` UAVs, ``n_actions`` levels).
        generator: the generator every draw comes from.
        pool: ``None`` draws a fresh action, then a fresh message, at every call; ``P`` draws
            ``P`` actions, then ``P`` messages, up front and cycles through them (the env
            benchmark: it measures the env, not the random-number generator).
    """

    def __init__(self, env: MultiTargetTrackingEnv, generator: torch.Generator, pool: int | None = None):
        if pool is not None and pool < 1:
            raise ValueError(f"pool must be None or >= 1, got {pool}")
        self.shape = (*env.batch_size, env.n)
        self.n_actions, self.msg_dim, self.device = env.cfg.n_actions, env.cfg.msg_dim, env.device
        self.generator = generator
        self.pool = None
        if pool is not None:
            actions = [self._action() for _ in range(pool)]
            self.pool = (actions, [self._message() for _ in range(pool)])
        self.restart()

    def _action(self) -> torch.Tensor:
        return torch.randint(0, self.n_actions, self.shape, generator=self.generator, device=self.device)

    def _message(self) -> torch.Tensor:
        shape = (*self.shape, self.msg_dim)
        return torch.rand(shape, generator=self.generator, device=self.device) * 2 - 1

    def restart(self) -> None:
        """Start the pool's cycle again from its first entry."""
        self._i = 0

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        if self.pool is None:
            td.set(K.ACTION, self._action())
            td.set(K.MESSAGE, self._message())
        else:
            actions, messages = self.pool
            td.set(K.ACTION, actions[self._i % len(actions)])
            td.set(K.MESSAGE, messages[self._i % len(messages)])
            self._i += 1
        return td


def random_policy(
    env: MultiTargetTrackingEnv, generator: torch.Generator, pool: int | None = None
) -> RandomPolicy:
    """Uniformly random heading levels and messages in [-1, 1] (:class:`RandomPolicy`)."""
    return RandomPolicy(env, generator, pool)


@torch.no_grad()
def run_episodes(
    policy: Policy | None,
    env: MultiTargetTrackingEnv,
    episodes: int,
    seed: int = 0,
    deterministic: bool = True,
    progress: bool = False,
    temperature: float = 1.0,
) -> dict[str, torch.Tensor]:
    """Run ``episodes`` full episodes (in batches of the env's batch size).

    With ``deterministic=False`` the actions are sampled with torch's global generator,
    seeded with ``seed`` for the call and restored afterwards, so a sampled evaluation is
    reproducible too and leaves the caller's random stream as it was.  ``temperature`` (sampled
    actions only) samples pi_a at ``logits / temperature``
    (:func:`uavcomm.modules.td_modules.action_temperature`); argmax actions need 1.

    Returns:
        metric name → ``[episodes]`` tensor of per-episode means over the
        ``max_steps`` steps (Eq. 27–30 are these means).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    temperature = check_temperature(temperature)
    if deterministic and temperature != 1.0:
        raise ValueError(f"temperature={temperature:g} needs sampled actions (deterministic=False)")
    if not deterministic:  # sampled actions draw from torch's global generator: seed it, restore it after
        devices = [env.device] if torch.device(env.device).type == "cuda" else []
        with torch.random.fork_rng(devices=devices), action_temperature(policy, temperature):
            torch.manual_seed(seed)
            return _run_episodes(policy, env, episodes, seed, deterministic, progress)
    return _run_episodes(policy, env, episodes, seed, deterministic, progress)


def _run_episodes(
    policy: Policy | None,
    env: MultiTargetTrackingEnv,
    episodes: int,
    seed: int,
    deterministic: bool,
    progress: bool,
) -> dict[str, torch.Tensor]:
    env.set_seed(seed)
    g = torch.Generator(device=env.device).manual_seed(seed)
    act = policy if policy is not None else random_policy(env, g)
    per_batch = max(1, env.batch_size.numel())
    n_batches = -(-episodes // per_batch)
    results: dict[str, list[torch.Tensor]] = {k: [] for k in METRIC_NAMES}
    mode = InteractionType.DETERMINISTIC if deterministic else InteractionType.RANDOM
    bar = range(n_batches)
    if progress:
        from tqdm import tqdm

        bar = tqdm(bar, unit="batch", leave=False)
    for _ in bar:
        sums = {k: torch.zeros(env.batch_size, device=env.device) for k in METRIC_NAMES}

        def add(step: TensorDictBase, sums: dict[str, torch.Tensor] = sums) -> None:
            for key in K.METRIC_KEYS:
                sums[key[-1]] += step.get(("next", *key)).float()

        run_steps(env, act, env.cfg.max_steps, on_step=add, interaction=mode)  # from env.reset()
        for k in METRIC_NAMES:
            results[k].append((sums[k] / env.cfg.max_steps).reshape(-1).cpu())
    return {k: torch.cat(v)[:episodes] for k, v in results.items()}


def evaluate_policy(
    policy: Policy | None,
    env: MultiTargetTrackingEnv,
    episodes: int,
    seed: int = 0,
    deterministic: bool = True,
    temperature: float = 1.0,
) -> dict[str, float]:
    """Mean of each metric over ``episodes`` episodes (``temperature``: :func:`run_episodes`)."""
    per_episode = run_episodes(
        policy, env, episodes, seed=seed, deterministic=deterministic, temperature=temperature
    )
    return {k: float(v.mean()) for k, v in per_episode.items()}


@torch.no_grad()
def channel_gap(
    policy: Callable | None,
    env: Any,
    episodes: int,
    seed: int = 0,
    deterministic: bool = True,
    coverage_p0: float | None = None,
    temperature: float = 1.0,
) -> dict[str, float]:
    """Coverage at message loss p = 0 minus at p = 1, on the same ``episodes`` fixed-seed episodes:
    what the neighbours' messages add (loss never touches slot 0, the UAV's own message).

    Args:
        policy: a TensorDict policy (as for :func:`evaluate_policy`).
        env: a :class:`~uavcomm.envs.MultiTargetTrackingEnv` with messages (``msg_dim > 0``).
            Its message loss / error probabilities are set to (0, 0) and (1, 0) for the two
            evaluations and restored afterwards.  Loss never touches slot 0 (the own message).
        episodes / seed / deterministic / temperature: as for ``evaluate_policy`` (the env and channel are
            reseeded, so both evaluations see the same initial states and target motions).
        coverage_p0: the coverage of this policy on these episodes with a perfect channel, if
            already known (e.g. the regular evaluation); skips the p = 0 evaluation.

    Returns:
        ``{"coverage_p0", "coverage_p1", "channel_gap"}``.
    """
    if env.cfg.msg_dim < 1:
        raise ValueError("channel_gap needs an env with messages (msg_dim >= 1)")
    channel = env.channel
    saved = (channel.loss_prob, channel.error_prob)
    out: dict[str, float] = {}
    try:
        for p in (0.0, 1.0):
            if p == 0.0 and coverage_p0 is not None:
                out["coverage_p0"] = float(coverage_p0)
                continue
            env.set_comm_failure(loss_prob=p, error_prob=0.0)
            metrics = evaluate_policy(
                policy, env, episodes, seed=seed, deterministic=deterministic, temperature=temperature
            )
            out[f"coverage_p{int(p)}"] = metrics["coverage"]
    finally:
        env.set_comm_failure(loss_prob=saved[0], error_prob=saved[1])
    out["channel_gap"] = out["coverage_p0"] - out["coverage_p1"]
    return out
