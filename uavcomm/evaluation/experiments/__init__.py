"""The experiments of the paper's section 6, each a plain function (also driven by ``uavcomm-eval``).

* :func:`run_scalability`   — Table 3 (6.4): policies × the eight Table 3 scenarios.
* :func:`run_comm_failure`  — Figs. 7–8 (6.5): message loss / error at p = 0, 0.1, ..., 1.
* :func:`run_curves`        — Fig. 5 (6.3): training curves over seeds, per algorithm.
* :func:`run_trajectories`  — Fig. 6 (6.3): one rendered episode per policy (PNG + GIF).
* :func:`run_message_probe` — beyond the paper: linear / MLP probes from the messages to the sender's state.
* :func:`run_bandwidth`     — beyond the paper: coverage against bits per UAV per step.
* :func:`run_comm_delay`    — beyond the paper: the metrics against the message delay k.

All episode batches are vectorised (one env batch per scenario, or chunks
bounded by :attr:`EvalSettings.max_agents_per_batch`) and seeded.
"""

from uavcomm.evaluation.experiments.bandwidth import run_bandwidth
from uavcomm.evaluation.experiments.comm_delay import DELAY_GRID, run_comm_delay
from uavcomm.evaluation.experiments.comm_failure import FAILURE_KINDS, run_comm_failure
from uavcomm.evaluation.experiments.curves import run_curves
from uavcomm.evaluation.experiments.message_probe import ProbeSettings, run_message_probe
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
    "message_probe",
    "bandwidth",
    "comm_delay",
)

__all__ = [
    "DELAY_GRID",
    "EXPERIMENTS",
    "FAILURE_KINDS",
    "METRIC_LABELS",
    "METRIC_NAMES",
    "P_GRID",
    "TABLE3_SCENARIOS",
    "EvalSettings",
    "ProbeSettings",
    "ScenarioRunner",
    "chunk_seed",
    "ci95",
    "format_table",
    "load_policies",
    "plan_chunks",
    "run_bandwidth",
    "run_comm_delay",
    "run_comm_failure",
    "run_curves",
    "run_message_probe",
    "run_scalability",
    "run_trajectories",
]
