"""File formats, one module each, below training and evaluation (both read and write them):

* :mod:`uavcomm.formats.checkpoint`: a run's ``checkpoint.pt`` (``uavcomm-checkpoint-v2``): file
  names, save, load, resume checks;
* :mod:`uavcomm.formats.policy_file`: policy files (``uavcomm-policy-v2``: π_a and π_c with their
  configs), export, reading (also a checkpoint's policy);
* :mod:`uavcomm.formats.replay_snapshot`: the replay segments a checkpoint names;
* :mod:`uavcomm.formats.onpolicy`: the on-policy learner's policy file (``uavcomm-onpolicy-v1``) and
  training checkpoint (``uavcomm-onpolicy-checkpoint-v1``, which also reads as a policy).

A file of an earlier format is refused with one line naming the converter
(``python tools/convert_to_v2.py``).  Nothing is imported eagerly here.
"""
