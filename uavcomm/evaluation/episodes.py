"""Evaluation of a policy on the environment: the metrics of Eq. 27–30 per episode.

Used by training (final evaluation) and by the experiments.  A policy is any
TensorDict callable that writes ``("agents","action")`` (and
``("agents","message")`` when the env has messages); ``None`` means uniformly
random actions and messages.  By default actions are deterministic (argmax of
π_a), as in the paper's tests.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, set_interaction_type

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv

METRIC_NAMES = tuple(key[-1] for key in K.METRIC_KEYS)


def random_policy(env: MultiTargetTrackingEnv, generator: torch.Generator) -> Callable:
    """Uniformly random heading levels and messages in [-1, 1]."""
    shape = (*env.batch_size, env.n)

    def act(td: TensorDictBase) -> TensorDictBase:
        td.set(K.ACTION, torch.randint(0, env.cfg.n_actions, shape, generator=generator, device=env.device))
        td.set(
            K.MESSAGE, torch.rand((*shape, env.cfg.msg_dim), generator=generator, device=env.device) * 2 - 1
        )
        return td

    return act


@torch.no_grad()
def run_episodes(
    policy: Callable | None,
    env: MultiTargetTrackingEnv,
    episodes: int,
    seed: int = 0,
    deterministic: bool = True,
    progress: bool = False,
) -> dict[str, torch.Tensor]:
    """Run ``episodes`` full episodes (in batches of the env's batch size).

    With ``deterministic=False`` the actions are sampled with torch's global generator,
    seeded with ``seed`` for the call and restored afterwards, so a sampled evaluation is
    reproducible too and leaves the caller's random stream as it was.

    Returns:
        metric name → ``[episodes]`` tensor of per-episode means over the
        ``max_steps`` steps (Eq. 27–30 are these means).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    if not deterministic:  # sampled actions draw from torch's global generator: seed it, restore it after
        devices = [env.device] if torch.device(env.device).type == "cuda" else []
        with torch.random.fork_rng(devices=devices):
            torch.manual_seed(seed)
            return _run_episodes(policy, env, episodes, seed, deterministic, progress)
    return _run_episodes(policy, env, episodes, seed, deterministic, progress)


def _run_episodes(policy, env, episodes: int, seed: int, deterministic: bool, progress: bool):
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
        td = env.reset()
        sums = {k: torch.zeros(env.batch_size, device=env.device) for k in METRIC_NAMES}
        for _ in range(env.cfg.max_steps):
            with set_interaction_type(mode):
                td = act(td)
            td, td_next = env.step_and_maybe_reset(td)
            for key in K.METRIC_KEYS:
                sums[key[-1]] += td.get(("next", *key)).float()
            td = td_next
        for k in METRIC_NAMES:
            results[k].append((sums[k] / env.cfg.max_steps).reshape(-1).cpu())
    return {k: torch.cat(v)[:episodes] for k, v in results.items()}


def evaluate_policy(
    policy: Callable | None,
    env: MultiTargetTrackingEnv,
    episodes: int,
    seed: int = 0,
    deterministic: bool = True,
) -> dict[str, float]:
    """Mean of each metric over ``episodes`` episodes."""
    per_episode = run_episodes(policy, env, episodes, seed=seed, deterministic=deterministic)
    return {k: float(v.mean()) for k, v in per_episode.items()}
