"""The experiments of the paper's section 6, each a plain function (also driven by ``uavcomm-eval``).

* :func:`run_scalability`   — Table 3 (6.4): policies × the eight Table 3 scenarios.
* :func:`run_comm_failure`  — Figs. 7–8 (6.5): message loss / error at p = 0, 0.1, ..., 1.
* :func:`run_curves`        — Fig. 5 (6.3): training curves over seeds, per algorithm.
* :func:`run_trajectories`  — Fig. 6 (6.3): one rendered episode per policy (PNG + GIF).

The experiments beyond the paper (message probes, bandwidth, message delay) are studies built on
these parts (``studies/message_probe/``, ``studies/bandwidth/``, ``studies/message_delay/``).

All episode batches are vectorised (one env batch per scenario, or chunks
bounded by :attr:`EvalSettings.max_agents_per_batch`) and seeded.
"""

from uavcomm.evaluation.experiments.comm_failure import FAILURE_KINDS, run_comm_failure
from uavcomm.evaluation.experiments.curves import run_curves
from uavcomm.evaluation.experiments.runner import ScenarioRunner, chunk_seed, plan_chunks
from uavcomm.evaluation.experiments.scalability import format_table, run_scalability
from uavcomm.evaluation.experiments.settings import EvalSettings, load_policies
from uavcomm.evaluation.experiments.stats import METRIC_LABELS, METRIC_NAMES, P_GRID, TABLE3_SCENARIOS, ci95
from uavcomm.evaluation.experiments.trajectories import run_trajectories

EXPERIMENTS = (
    "scalability",
    "comm_failure",
    "curves",
    "trajectories",
)

__all__ = [
    "EXPERIMENTS",
    "FAILURE_KINDS",
    "METRIC_LABELS",
    "METRIC_NAMES",
    "P_GRID",
    "TABLE3_SCENARIOS",
    "EvalSettings",
    "ScenarioRunner",
    "chunk_seed",
    "ci95",
    "format_table",
    "load_policies",
    "plan_chunks",
    "run_comm_failure",
    "run_curves",
    "run_scalability",
    "run_trajectories",
]
