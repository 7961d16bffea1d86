"""Training: Algorithm 1 (the learner, the run loop, its config and the checkpoint format) and the
on-policy learner's run loop (:mod:`uavcomm.training.onpolicy_loop`, ``uavcomm-train learner=…``).

* :mod:`uavcomm.training.checkpoint`: ``checkpoint.pt`` (``uavcomm-checkpoint-v1``) and the
  replay segments: file names, format strings, save, load, resume checks, to-policy;
* :mod:`uavcomm.training.learner` (``Learner``: networks, losses, optimisers, replay, one update) and
  :mod:`uavcomm.train` (the run loop, ``uavcomm-train``).

Nothing is imported eagerly here, so that the evaluation layer can read checkpoints without
building the training stack.
"""
