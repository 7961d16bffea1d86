"""The episode seed streams: **validation** for every decision, **test** (sealed) for final tables.

An evaluation of ``E`` episodes on stream ``s`` seeds the env with :func:`stream_seed` and runs the
episodes in order, so the same stream gives the same episodes on every machine and every run.

* ``validation`` (base 500 000): periodic evaluations during training, policy selection, tuning of
  any weight, threshold or recipe, and every development decision.  Published numbers measured here
  say "validation".
* ``test`` (base 9 000 000, sealed): used only for the final tables of RESULTS.md, after every
  choice is made.  Nothing is tuned, selected or decided on it.

Both are disjoint from the training streams (a training run seeds its swarms with ``seed`` and its
env generator advances from there: far below 500 000 for any budget) and from the older evaluation
seeds of Algorithm 1's runs (``seed + 10000`` and ``seed + 20000``), which served to tune the
demonstrator and the search grid and are therefore not sealed.
"""

from __future__ import annotations

__all__ = ["STREAMS", "stream_seed"]

#: stream name -> base seed.
STREAMS = {"validation": 500_000, "test": 9_000_000}


def stream_seed(stream: str, offset: int = 0) -> int:
    """The env seed of ``stream`` (``validation`` / ``test``), shifted by ``offset`` (e.g. a scenario
    index, so every Table 3 scenario gets its own episodes)."""
    if stream not in STREAMS:
        raise ValueError(f"stream must be one of {tuple(STREAMS)}, got {stream!r}")
    if isinstance(offset, bool) or not isinstance(offset, int) or not 0 <= offset < 100_000:
        raise ValueError(f"stream offset must be an integer in [0, 99999], got {offset!r}")
    return STREAMS[stream] + offset
