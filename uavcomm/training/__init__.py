"""Training: Algorithm 1 (the learner, the run loop and its config) and the on-policy learner's run
loop (:mod:`uavcomm.training.onpolicy_loop`, ``uavcomm-train learner=…``).

* :mod:`uavcomm.training.config`: the run config, nested by component, and its checks;
* :mod:`uavcomm.training.learner` (``Learner``: networks, losses, optimisers, replay, one update;
  what it keeps and restores is :mod:`~uavcomm.training.learner_state`, Adam and the learning-rate
  schedule :mod:`~uavcomm.training.optim`) and
  :mod:`uavcomm.training.loop` (the run loop: :mod:`~uavcomm.training.start` reads and checks what a
  run starts from, :mod:`~uavcomm.training.run` trains it; ``uavcomm-train`` is :mod:`uavcomm.train`).

The files a run writes (``checkpoint.pt``, the replay segments, policy files) are
:mod:`uavcomm.formats`.  Nothing is imported eagerly here.
"""
