"""Old import path of the experiments' shared machinery (issue 12): split into
:mod:`uavcomm.evaluation.experiments.runner` (chunks, worker processes, running),
:mod:`~uavcomm.evaluation.experiments.settings` (settings, scenarios, policies, progress) and
:mod:`~uavcomm.evaluation.experiments.stats` (constants, confidence intervals, CSV)."""

from uavcomm.evaluation.experiments.runner import *  # noqa: F403
from uavcomm.evaluation.experiments.runner import __all__ as _runner_all
from uavcomm.evaluation.experiments.settings import *  # noqa: F403
from uavcomm.evaluation.experiments.settings import __all__ as _settings_all
from uavcomm.evaluation.experiments.stats import *  # noqa: F403
from uavcomm.evaluation.experiments.stats import __all__ as _stats_all

__all__ = [*_runner_all, *_settings_all, *_stats_all]
