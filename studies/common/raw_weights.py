"""Write the trained (not averaged) policy of a ``trainer.policy_ema`` run as a policy spec.

    python studies/common/raw_weights.py runs/algorithm1/PVe2k_c03_pair_ema999_s0 /tmp/raw_s0.pt
    python studies/common/raw_weights.py ... && python studies/common/evaluate.py /tmp/raw_s0.pt

A run with ``trainer.policy_ema`` exports and evaluates the moving average of pi_a's and pi_c's
weights; its ``checkpoint.pt`` also holds the trained weights themselves, which collected the
data. This writes the checkpoint again without the average (a checkpoint is a policy spec that
every loader reads), so that both policies of one training run can be evaluated on the same
episodes: a paired comparison, the training being the same.
"""

from __future__ import annotations

import argparse
import os
import tempfile
from pathlib import Path

import torch


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, help="the run directory (its checkpoint.pt) or a checkpoint file")
    p.add_argument("out", type=Path, help="where to write the checkpoint without the averaged weights")
    args = p.parse_args()
    src = args.run / "checkpoint.pt" if args.run.is_dir() else args.run
    if not src.is_file():
        raise SystemExit(f"run: no checkpoint at {src}")
    ckpt = torch.load(src, map_location="cpu", weights_only=False)
    learner = ckpt.get("learner") if isinstance(ckpt, dict) else None
    if not isinstance(learner, dict) or not learner.get("policy_ema"):
        raise SystemExit(f"run: {src} holds no averaged weights (trained without trainer.policy_ema)")
    learner["policy_ema"] = {}
    # the trained weights are the policy now; written whole or not at all
    fd, tmp = tempfile.mkstemp(dir=args.out.parent, suffix=".tmp")
    os.close(fd)
    try:
        torch.save(ckpt, tmp)
        os.replace(tmp, args.out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    print(f"wrote {args.out}: the trained weights of {src} (episode {ckpt.get('episode')})")


if __name__ == "__main__":
    main()
