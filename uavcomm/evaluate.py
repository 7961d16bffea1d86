"""Old name of :mod:`uavcomm.eval_cli` (the ``uavcomm-eval`` command line; renamed in issue 12 so that
it no longer sits beside the package :mod:`uavcomm.evaluation`).

``import uavcomm.evaluate`` gives the module :mod:`uavcomm.eval_cli` itself, and
``python -m uavcomm.evaluate ...`` runs its ``main``.
"""

import sys

from uavcomm import eval_cli

if __name__ == "__main__":
    eval_cli.main()
else:
    sys.modules[__name__] = eval_cli
