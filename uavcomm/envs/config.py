"""Configuration of the multi-target-tracking world (paper Table 1 defaults).

Every field is validated by :meth:`TrackingConfig.validate` before any tensor
is allocated; an invalid value raises ``ValueError`` naming the field and its
valid range.  The same dataclass is the Hydra structured-config schema of the
``env`` group (``uavcomm/conf/env/*.yaml``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

#: what happens at the map edge (``uav_boundary``, ``target_boundary``).
BOUNDARY_MODES = ("clamp", "reflect")
#: neighbour / target search (``neighbour_search``).
NEIGHBOUR_SEARCHES = ("auto", "dense", "grid")
#: initial UAV positions (``uav_start``).
UAV_STARTS = ("uniform", "center")
#: entries of the paper's o_B: the W, E, S, N edge distances, cos and sin of the heading.
BOUNDARY_FEATURES = 6
#: entries ``search_memory`` appends to o_B after those (:mod:`uavcomm.envs.search`).
SEARCH_FEATURES = 4
#: what a UAV's search map holds (``search_share``).
SEARCH_SHARES = ("own", "neighbours")
#: the search memory's parameters: a policy trained with ``search_memory`` needs the same ones.
SEARCH_FIELDS = ("search_share", "search_cell", "search_tau", "search_radius", "search_distance_cost")


@dataclass
class TrackingConfig:
    """World parameters.  Defaults are the paper's training scenario (Table 1).

    Choices the paper leaves open are marked *(choice)*; the README explains them.
    """

    #: n, number of UAVs (Table 1: 10).
    n_uavs: int = 10
    #: m, number of ground targets (Table 1: 10).
    n_targets: int = 10
    #: side of the square area in metres, x_max = y_max (Table 1: 2 km).
    map_size: float = 2000.0
    #: d_c, communication range in metres (Table 1: 500 m).
    comm_range: float = 500.0
    #: d_o, observation range in metres (Table 1: 200 m); also r_o of Eq. 6-8.
    obs_range: float = 200.0
    #: v_U, UAV speed in m/s (Table 1: 20 m/s).
    uav_speed: float = 20.0
    #: maximum UAV heading rate in deg/s (Table 1: 30 deg/s).
    uav_max_turn_rate: float = 30.0
    #: N_a, number of discrete heading-rate levels (Table 1: 7), Eq. 5.
    n_actions: int = 7
    #: v_T, target speed in m/s (Table 1: 5 m/s).
    target_speed: float = 5.0
    #: maximum target heading rate in deg/s (Table 1: 30 deg/s); the rate is
    #: drawn uniformly in [-max, max] each step *(choice)*.
    target_max_turn_rate: float = 30.0
    #: Δt in seconds *(choice: 1 s)*.
    dt: float = 1.0
    #: episode length; episodes truncate after this many steps (Table 2: 200).
    max_steps: int = 200
    #: message dimension d (Table 2: 100); 0 means no message (No-Comm).
    msg_dim: int = 100
    #: K-1, cap on neighbours per UAV in the padded graph, nearest first *(choice)*.
    max_neighbours: int = 16
    #: K_T, cap on observed targets per UAV in the padded observation, nearest
    #: first *(choice)*.  Rewards and metrics always count every target.
    max_obs_targets: int = 10
    #: UAV boundary handling: "clamp" (Eq. 4 literally: positions are clipped to
    #: the area, heading kept) or "reflect" (heading mirrored) *(choice)*.
    uav_boundary: str = "clamp"
    #: target boundary handling: "reflect" or "clamp" *(choice: reflect)*.
    target_boundary: str = "reflect"
    #: UAV start: "uniform" over the area, or "center" (uniform in a d_c × d_c
    #: square at the centre, like a launch from a base) *(choice: uniform)*.
    uav_start: str = "uniform"
    #: o_B distances to the edges are divided by this range and clipped to 1;
    #: None means comm_range *(choice)*.
    boundary_obs_range: float | None = None
    #: probability that a message on a neighbour link is lost (section 6.5).
    msg_loss_prob: float = 0.0
    #: probability that a message on a neighbour link arrives as noise (6.5);
    #: needs ``materialize_received``.
    msg_error_prob: float = 0.0
    #: standard deviation of the noise that replaces an erroneous message.
    msg_noise_std: float = 1.0
    #: k, message delay in steps (beyond the paper): c_t^i holds the neighbours' m_{t-1-k},
    #: zeros for the first k + 1 observations of an episode; loss / error act on the delivered
    #: message (``uavcomm.envs.channel``).  0 = the paper's m_{t-1}.  In [0, max_steps - 1].
    msg_delay: int = 0
    #: emit ("agents", "received_messages") [*B, n, K, d]; needed for message error.
    materialize_received: bool = False
    #: emit the privileged neighbour geometry ("agents", "critic", "peers" / "peers_mask"),
    #: the input of a centralised critic (``algorithm.critic_peers``); no policy reads it.
    peers: bool = False
    #: neighbour search: "auto", "dense" (all pairs, small swarms) or "grid"
    #: (uniform cell grid, O(n) memory, large swarms).
    neighbour_search: str = "auto"
    #: check every action (range, shape) and message (shape, finite: no NaN/inf) at every step.
    validate_actions: bool = True
    #: beyond the paper: each UAV keeps a map of where it has looked and
    #: o_B gains :data:`SEARCH_FEATURES` = 4 entries from it: the direction to its *search cell*
    #: (the most promising cell within ``search_radius``) in its heading frame (ahead, left), that
    #: cell's value and its distance / search_radius (:mod:`uavcomm.envs.search`).  False = the
    #: paper's o_B of 6 entries.
    search_memory: bool = False
    #: what a UAV's map holds: "own" (what it has seen itself: nothing is communicated) or
    #: "neighbours" (also what each neighbour whose message it received saw when it sent it: a
    #: position beacon on the message, lost with it; needs msg_dim > 0 and msg_delay = 0).
    search_share: str = "neighbours"
    #: cell size of the search map in metres (> 0); the map has ceil(map_size / cell)² cells.
    search_cell: float = 100.0
    #: seconds after which a cell looked at is worth 1 - 1/e again (> 0): the time for a target
    #: to have moved in (d_o / v_T = 40 s by default).
    search_tau: float = 40.0
    #: how far the search cell may be, in metres (> obs_range).
    search_radius: float = 600.0
    #: value a cell loses per search_radius of distance (>= 0): nearer cells first.
    search_distance_cost: float = 0.15
    #: run the search features through ``torch.compile`` (needs ``search_memory``; eager if compiling
    #: fails, with one warning): the same features within float rounding, the search-memory step
    #: about 2x faster at B = 1024 on CPU, after a first compilation per batch shape (2-8 s with
    #: a warm inductor cache, ~20 s cold).
    compile_search: bool = False

    @property
    def boundary_dim(self) -> int:
        """Width of o_B: 6 (edge distances, cos/sin heading), plus 4 with ``search_memory``."""
        return BOUNDARY_FEATURES + (SEARCH_FEATURES if self.search_memory else 0)

    @property
    def boundary_range(self) -> float:
        """The distance o_B's edge distances are divided by and clipped at: ``boundary_obs_range``,
        else d_c (section 4.1.2's GEO-fencing read-out)."""
        return float(self.boundary_obs_range or self.comm_range)

    def validate(self) -> TrackingConfig:
        """Raise ``ValueError`` naming the first invalid field and its range."""

        def positive(name: str, integer: bool = False) -> None:
            v = getattr(self, name)
            if integer:
                if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                    raise ValueError(f"env.{name} must be an integer >= 1, got {v!r}")
            else:
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                    raise ValueError(f"env.{name} must be a finite number > 0, got {v!r}")

        for name in ("n_uavs", "n_targets", "max_steps", "max_neighbours", "max_obs_targets"):
            positive(name, integer=True)
        for name in ("map_size", "comm_range", "obs_range", "uav_speed", "dt", "msg_noise_std"):
            positive(name)
        for name in ("search_memory", "compile_search"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"env.{name} must be true or false, got {getattr(self, name)!r}")
        if self.compile_search and not self.search_memory:
            raise ValueError(
                "env.compile_search=true needs env.search_memory=true (it compiles the search features)"
            )
        for name in ("search_cell", "search_tau", "search_radius"):
            positive(name)
        if self.search_radius <= self.obs_range:
            raise ValueError(
                f"env.search_radius must be > env.obs_range = {self.obs_range} (the search cell lies "
                f"beyond what the UAV sees), got {self.search_radius!r}"
            )
        v = self.search_distance_cost
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ValueError(f"env.search_distance_cost must be a finite number >= 0, got {v!r}")
        if self.search_share not in SEARCH_SHARES:
            raise ValueError(f"env.search_share must be one of {SEARCH_SHARES}, got {self.search_share!r}")
        if self.search_memory and self.search_share == "neighbours" and (self.msg_dim == 0 or self.msg_delay):
            raise ValueError(
                "env.search_share='neighbours' sends position beacons on the messages: it needs "
                f"env.msg_dim > 0 and env.msg_delay = 0 (got msg_dim={self.msg_dim}, "
                f"msg_delay={self.msg_delay}); use env.search_share='own'"
            )
        if self.boundary_obs_range is not None:
            positive("boundary_obs_range")
        for name in ("uav_max_turn_rate", "target_max_turn_rate", "target_speed"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"env.{name} must be a finite number >= 0, got {v!r}")
        if isinstance(self.n_actions, bool) or not isinstance(self.n_actions, int) or self.n_actions < 2:
            raise ValueError(f"env.n_actions must be an integer >= 2 (Eq. 5), got {self.n_actions!r}")
        if isinstance(self.msg_dim, bool) or not isinstance(self.msg_dim, int) or self.msg_dim < 0:
            raise ValueError(f"env.msg_dim must be an integer >= 0, got {self.msg_dim!r}")
        for name in ("msg_loss_prob", "msg_error_prob"):
            check_probability(name, getattr(self, name))
        check_delay(self.msg_delay, self.max_steps)
        if self.msg_error_prob > 0 and not self.materialize_received:
            raise ValueError(
                "env.msg_error_prob > 0 needs env.materialize_received=True "
                "(erroneous messages are delivered through ('agents', 'received_messages'))"
            )
        for name, allowed in (
            ("uav_boundary", BOUNDARY_MODES),
            ("target_boundary", BOUNDARY_MODES),
            ("neighbour_search", NEIGHBOUR_SEARCHES),
            ("uav_start", UAV_STARTS),
        ):
            if getattr(self, name) not in allowed:
                raise ValueError(f"env.{name} must be one of {allowed}, got {getattr(self, name)!r}")
        return self

    @classmethod
    def from_kwargs(cls, **kwargs) -> TrackingConfig:
        """Build from keyword arguments, rejecting unknown names."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(kwargs) - known)
        if unknown:
            raise ValueError(f"unknown env config key(s) {unknown}; valid keys: {sorted(known)}")
        return cls(**kwargs).validate()


def check_probability(name: str, value: float) -> None:
    """Raise ``ValueError`` unless ``0 <= value <= 1``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0.0 <= value <= 1.0):
        raise ValueError(f"env.{name} must be a probability in [0, 1], got {value!r}")


def check_delay(value: int, max_steps: int | None = None) -> None:
    """Raise ``ValueError`` unless ``value`` (``msg_delay``) is an integer in ``[0, max_steps - 1]``."""
    top = "" if max_steps is None else f", <= max_steps - 1 = {max_steps - 1}"
    bad = isinstance(value, bool) or not isinstance(value, int) or value < 0
    if bad or (max_steps is not None and value >= max_steps):
        raise ValueError(
            f"env.msg_delay must be an integer >= 0{top} (steps a message is in flight), got {value!r}"
        )
