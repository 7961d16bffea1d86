"""Evaluation: running, loading and looking at policies (section 6).

* :mod:`uavcomm.evaluation.episodes`: the one episode loop (:func:`run_steps`, also used by
  training collection, rendering and the benchmarks), the metrics of Eq. 27–30 per episode
  (:func:`run_episodes`, :func:`evaluate_policy`) and the uniformly random policy;
* :mod:`uavcomm.evaluation.policy_loading`: loading any policy by name (a file, a checkpoint, a run
  directory, a shipped policy under ``uavcomm/shipped_policies/``, a built-in; the file formats
  are :mod:`uavcomm.formats`; what it returns is :mod:`uavcomm.evaluation.loaded_policy`); CLI
  ``python -m uavcomm.policies``;
* :mod:`uavcomm.evaluation.reference`: the hand-written reference controller;
* :mod:`uavcomm.evaluation.render`: trajectories, snapshots and animations;
* :mod:`uavcomm.evaluation.experiments`: the section-6 experiments (runner, settings, statistics;
  CLI ``uavcomm-eval``, :mod:`uavcomm.eval_cli`; its schema :mod:`uavcomm.evaluation.config`, the
  table it prints :mod:`uavcomm.evaluation.report`).

The episode runner's names are importable from here (``from uavcomm.evaluation import
evaluate_policy``); the other modules are imported on use.
"""

from uavcomm.evaluation.episodes import (
    METRIC_NAMES,
    RandomPolicy,
    channel_gap,
    evaluate_policy,
    random_policy,
    run_episodes,
    run_steps,
)

__all__ = [
    "METRIC_NAMES",
    "RandomPolicy",
    "channel_gap",
    "evaluate_policy",
    "random_policy",
    "run_episodes",
    "run_steps",
]
