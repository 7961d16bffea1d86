"""The composability kit on TorchRL envs that are not VMAS: always runs.

* ``NeighbourGraph`` equals the env's own graph on the same positions (dense and grid search,
  root and ``"next"``, a 2-d env batch), and its received mask follows the loss model;
* ``MessageRelay`` equals the env's own message channel, zeros at reset, partial resets respected;
* ``EntityView`` cuts a flat observation into own features and an entity set;
* ``build_algorithm`` takes N_a from an action spec and refuses a mismatch;
* ``CommunicationLoss(next_action="rollout")`` equals ``"stored"`` on the shifted actions;
* the VMAS example's ``train`` runs both losses on the (non-VMAS) ``CoverEnv`` example.
"""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Categorical, Composite, OneHot, Unbounded
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.utils import check_env_specs, step_mdp

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.kit import (
    VIEW_ENTITIES,
    VIEW_ENTITIES_MASK,
    VIEW_KEYS,
    VIEW_OWN,
    EntityView,
    MessageRelay,
    NeighbourGraph,
    module_dims,
    neighbour_graph,
)
from uavcomm.modules import AlgorithmConfig, build_algorithm
from uavcomm.objectives import ActionValueLoss, CommunicationLoss

ROOT = Path(__file__).resolve().parents[1]
SMALL = dict(hidden_sizes=[16], code_dim=16, gat_dim=8, msg_dim=6, encoder_hidden_sizes=[8])
KIT = ("agents", "kit")
KIT_KEYS = dict(
    neighbours_key=(*KIT, "neighbours"),
    neighbours_mask_key=(*KIT, "neighbours_mask"),
    received_mask_key=(*KIT, "received_mask"),
)


def load_example(name: str):
    path = ROOT / "examples" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def env_graph_transform(env: MultiTargetTrackingEnv, search: str, **kw) -> NeighbourGraph:
    """A NeighbourGraph set up as the env's own search, writing beside the env's keys."""
    c = env.cfg
    return NeighbourGraph(
        K.UAV_POS,
        radius=c.comm_range,
        max_neighbours=c.max_neighbours,
        search=search,
        extent=(0.0, c.map_size),
        min_cell=max(c.comm_range, 2 * c.obs_range),
        **KIT_KEYS,
        **kw,
    )


# --------------------------------------------------------------------------- NeighbourGraph
@pytest.mark.parametrize(
    "search, kw",
    [
        ("dense", dict(n_uavs=10, n_targets=10)),  # the paper scenario, all pairs
        ("dense", dict(n_uavs=12, n_targets=5, map_size=1000.0, max_neighbours=3)),  # cap: nearest first
        ("grid", dict(n_uavs=90, n_targets=90, map_size=6000.0, max_neighbours=4)),  # the env's grid
    ],
)
def test_graph_equals_the_envs_own_graph(search, kw):
    base = MultiTargetTrackingEnv(batch_size=(2, 2), seed=3, msg_dim=0, **kw)
    assert (base._grid is not None) == (search == "grid")
    env = TransformedEnv(base, env_graph_transform(base, search))
    td = env.rollout(4)  # [2, 2, 4]
    assert td[(*KIT, "neighbours")].shape == (2, 2, 4, base.n, base.n_slots)
    for part in (td, td["next"]):
        assert torch.equal(part[(*KIT, "neighbours")], part[K.NEIGHBOURS])
        assert torch.equal(part[(*KIT, "neighbours_mask")], part[K.NEIGHBOURS_MASK])
        assert torch.equal(part[(*KIT, "received_mask")], part[K.NEIGHBOURS_MASK])  # no loss
    assert env.observation_spec[(*KIT, "neighbours")].shape == (2, 2, base.n, base.n_slots)
    # as a module on stored data that lacks the graph: root and "next" filled the same way
    bare = td.exclude(*[k for k in td.keys(True, True) if k[-2:-1] == ("kit",)])
    assert (*KIT, "neighbours") not in bare.keys(True, True)
    env.transform(bare)
    for key in KIT_KEYS.values():
        assert torch.equal(bare[key], td[key]) and torch.equal(bare["next", key], td["next", key])


def test_graph_layout_by_hand():
    pos = torch.tensor([[[0.0, 0.0], [0.1, 0.0], [0.3, 0.0], [5.0, 5.0]]])
    nb, mask = neighbour_graph(pos, radius=0.25, max_neighbours=2)
    assert nb.shape == (1, 4, 3) and mask.shape == (1, 4, 3)
    assert torch.equal(nb[0, :, 0], torch.arange(4)) and mask[..., 0].all()  # slot 0 = self
    assert nb[0, 0].tolist() == [0, 1, 0] and mask[0, 0].tolist() == [True, True, False]
    assert nb[0, 1].tolist() == [1, 0, 2] and mask[0, 1].all()
    assert nb[0, 3].tolist() == [3, 3, 3] and mask[0, 3].tolist() == [True, False, False]  # padded: own
    # over the cap the nearest are kept, nearest first
    nb, mask = neighbour_graph(pos, radius=1.0, max_neighbours=1)
    assert nb[0, :3, 1].tolist() == [1, 0, 1] and mask[0, :3].all()
    # one agent: K = 1, only itself
    nb, mask = neighbour_graph(pos[:, :1], radius=1.0)
    assert nb.tolist() == [[[0]]] and mask.tolist() == [[[True]]]


def test_grid_on_the_datas_own_extent_gives_the_dense_graph():
    gen = torch.Generator().manual_seed(0)
    pos = torch.rand(3, 200, 2, generator=gen) * 10.0 - 5.0  # negative coordinates too
    (nb_d, m_d) = neighbour_graph(pos, radius=0.7, max_neighbours=6, search="dense")
    (nb_g, m_g) = neighbour_graph(pos, radius=0.7, max_neighbours=6, search="grid")  # extent from the data
    assert torch.equal(m_d.sum(-1), m_g.sum(-1))  # as many neighbours per agent
    assert (m_d.sum(-1) == 7).any()  # the cap is hit somewhere (nearest first)
    # the same neighbour sets (within the cap the slot order may follow the cells)
    big = pos.shape[1]
    assert torch.equal(
        torch.where(m_d, nb_d, big).sort(-1).values, torch.where(m_g, nb_g, big).sort(-1).values
    )


def test_received_mask_follows_the_loss_model():
    pos = torch.rand(4, 30, 2, generator=torch.Generator().manual_seed(1))
    graph = NeighbourGraph(("agents", "pos"), radius=0.5, max_neighbours=8, loss_prob=0.5, seed=0)
    td = TensorDict({"agents": TensorDict({"pos": pos}, batch_size=(4, 30))}, batch_size=(4,))
    graph(td)
    mask, received = td[K.NEIGHBOURS_MASK], td[K.RECEIVED_MASK]
    assert received[..., 0].all() and not (received & ~mask).any()  # slot 0 never lost; a subset
    links = mask[..., 1:].sum()
    lost = (mask & ~received)[..., 1:].sum()
    assert links > 200 and 0.35 < lost / links < 0.65
    again = NeighbourGraph(("agents", "pos"), radius=0.5, max_neighbours=8, loss_prob=0.5, seed=0)
    assert torch.equal(again(td.clone())[K.RECEIVED_MASK], received)  # seeded
    everything = NeighbourGraph(("agents", "pos"), radius=0.5, max_neighbours=8, loss_prob=1.0)
    rec = everything(td.clone())[K.RECEIVED_MASK]
    assert rec[..., 0].all() and not rec[..., 1:].any()


def test_graph_from_columns_of_a_flat_observation():
    obs = torch.cat([torch.rand(2, 6, 2), torch.randn(2, 6, 5)], -1)  # x, y then other features
    td = TensorDict({"agents": TensorDict({"observation": obs}, batch_size=(2, 6))}, batch_size=(2,))
    NeighbourGraph(("agents", "observation"), columns=(0, 2), radius=0.4, max_neighbours=3)(td)
    nb, mask = neighbour_graph(obs[..., :2], radius=0.4, max_neighbours=3)
    assert torch.equal(td[K.NEIGHBOURS], nb) and torch.equal(td[K.NEIGHBOURS_MASK], mask)


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(radius=0.0), "radius must be a finite number > 0"),
        (dict(radius=float("nan")), "radius"),
        (dict(radius=1.0, max_neighbours=0), "max_neighbours must be an integer >= 1"),
        (dict(radius=1.0, columns=(0, 3)), r"columns must be \(start, start \+ 2\)"),
        (dict(radius=1.0, search="kd"), "search must be one of"),
        (dict(radius=1.0, extent=(1.0, 0.0)), "low < high"),
        (dict(radius=1.0, loss_prob=1.5), r"loss_prob must be a probability in \[0, 1\]"),
    ],
)
def test_graph_bad_arguments(kw, match):
    with pytest.raises(ValueError, match=match):
        NeighbourGraph(("agents", "pos"), **kw)


def test_graph_bad_inputs_name_the_key():
    td = TensorDict({"agents": TensorDict({"obs": torch.zeros(2, 3, 5)}, batch_size=(2, 3))}, batch_size=(2,))
    with pytest.raises(ValueError, match=r"'obs'\).*last dim must be 2"):
        NeighbourGraph(("agents", "obs"), radius=1.0)(td)
    with pytest.raises(ValueError, match="needs at least 8"):
        NeighbourGraph(("agents", "obs"), radius=1.0, columns=(6, 8))(td)
    with pytest.raises(KeyError, match="position key"):
        NeighbourGraph(("agents", "pos"), radius=1.0)(td)
    with pytest.raises(ValueError, match=r"\[\*B, n, 2\]"):
        neighbour_graph(torch.zeros(4, 3), radius=1.0)


# --------------------------------------------------------------------------- MessageRelay
def relay_env(batch: int = 3, d: int = 4) -> TransformedEnv:
    base = MultiTargetTrackingEnv(batch_size=(batch,), seed=0, n_uavs=5, n_targets=3, msg_dim=d)
    return TransformedEnv(base, MessageRelay(d, messages_key=("agents", "kit_messages")))


def test_relay_equals_the_envs_channel_and_zeros_at_reset():
    env = relay_env()
    check_env_specs(env)
    td = env.rollout(4)  # random actions, random messages (the env's action spec has them)
    assert torch.equal(td["agents", "kit_messages"][:, 0], torch.zeros(3, 5, 4))  # zeros at reset
    assert torch.equal(td["next", "agents", "kit_messages"], td["agents", "message"])  # m_t at t+1
    assert torch.equal(td["agents", "kit_messages"][:, 1:], td["agents", "message"][:, :-1])
    assert torch.equal(td["agents", "kit_messages"], td[K.MESSAGES])  # the env's own relay
    assert torch.equal(td["next", "agents", "kit_messages"], td[("next", *K.MESSAGES)])


def test_relay_partial_reset():
    env = relay_env()
    td = env.reset()
    td.set(K.MESSAGE, torch.rand(3, 5, 4))
    td.set(K.ACTION, torch.zeros(3, 5, dtype=torch.long))
    sent = td[K.MESSAGE].clone()
    td = step_mdp(env.step(td))
    assert torch.equal(td["agents", "kit_messages"], sent)
    td.set("_reset", torch.tensor([[True], [False], [True]]))
    td = env.reset(td)  # envs 0 and 2 start again, env 1 goes on
    msgs = td["agents", "kit_messages"]
    assert torch.equal(msgs[0], torch.zeros(5, 4)) and torch.equal(msgs[2], torch.zeros(5, 4))
    assert torch.equal(msgs[1], sent[1])
    assert torch.equal(msgs, td[K.MESSAGES])  # as the env's own channel
    # the same through step_and_maybe_reset (what collectors call)
    td.set(K.MESSAGE, torch.rand(3, 5, 4))
    td.set(K.ACTION, torch.zeros(3, 5, dtype=torch.long))
    _, nxt = env.step_and_maybe_reset(td)
    assert torch.equal(nxt["agents", "kit_messages"], td[K.MESSAGE])  # nobody done: relayed


def test_relay_adds_the_message_to_a_foreign_action_spec_and_checks_it():
    ex = load_example("att_message_on_foreign_env")
    base = ex.CoverEnv(n_agents=4, n_landmarks=2, batch=2, max_steps=5)
    assert ("agents", "message") not in base.full_action_spec.keys(True, True)
    env = TransformedEnv(base, MessageRelay(3))
    assert env.full_action_spec["agents", "message"].shape == (2, 4, 3)
    assert env.observation_spec["agents", "messages"].shape == (2, 4, 3)
    check_env_specs(env)
    td = env.reset()
    assert torch.equal(td["agents", "messages"], torch.zeros(2, 4, 3))
    td.set(K.ACTION, torch.zeros(2, 4, dtype=torch.long))
    with pytest.raises(KeyError, match="policy must write"):
        env.step(td.clone())
    td.set(K.MESSAGE, torch.zeros(2, 4, 5))
    with pytest.raises(ValueError, match="msg_dim=3"):
        env.step(td)
    with pytest.raises(ValueError, match="msg_dim must be an integer >= 1"):
        MessageRelay(0)


# --------------------------------------------------------------------------- EntityView
def test_entity_view():
    obs = torch.randn(2, 3, 10)
    obs[0, 1, 6:8] = 0.0  # entity 1 of agent (0, 1): all zero -> not real
    td = TensorDict({"agents": TensorDict({"observation": obs}, batch_size=(2, 3))}, batch_size=(2,))
    EntityView(("agents", "observation"), own=(0, 4), entities=(4, 10), entity_dim=2)(td)
    assert torch.equal(td[VIEW_OWN], obs[..., :4])
    assert torch.equal(td[VIEW_ENTITIES], obs[..., 4:].reshape(2, 3, 3, 2))
    mask = td[VIEW_ENTITIES_MASK]
    assert mask.shape == (2, 3, 3) and mask.sum() == 17 and not mask[0, 1, 1]
    with pytest.raises(ValueError, match="not a multiple of entity_dim=4"):
        EntityView(("agents", "observation"), entities=(4, 10), entity_dim=4)
    with pytest.raises(ValueError, match="needs 12"):
        EntityView(("agents", "observation"), entities=(4, 12), entity_dim=2)(td)


# --------------------------------------------------------------------------- build_algorithm
def test_build_algorithm_takes_n_actions_from_the_action_spec():
    cfg = AlgorithmConfig.preset("att_message", **SMALL)
    spec = Categorical(n=9, shape=(4, 3), dtype=torch.int64)
    mods = build_algorithm(cfg, action_spec=spec, seed=0)
    assert mods.action_net.n_actions == 9 and mods.q_net.n_actions == 9
    env = MultiTargetTrackingEnv(batch_size=(2,), seed=0, n_uavs=3, n_targets=2, msg_dim=6)
    td = mods.policy(env.reset())
    assert td[("agents", "logits")].shape == (2, 3, 9) and int(td[K.ACTION].max()) < 9
    # a Composite holding the action (e.g. env.full_action_spec): its ("agents", "action") leaf
    full = Composite(agents=Composite(action=spec, message=Unbounded((4, 3, 6)), shape=(4, 3)), shape=(4,))
    assert build_algorithm(cfg, action_spec=full).action_net.n_actions == 9
    assert build_algorithm(cfg, n_actions=9, action_spec=spec).action_net.n_actions == 9  # agreeing
    assert build_algorithm(cfg).action_net.n_actions == 7  # Table 1 default, unchanged
    assert build_algorithm(cfg, 5).action_net.n_actions == 5


def test_build_algorithm_refuses_a_mismatch_and_non_categorical_specs():
    cfg = AlgorithmConfig.preset("no_comm")
    with pytest.raises(
        ValueError, match=r"n_actions=7 does not match action_spec\[\('agents', 'action'\)\].*n=9"
    ):
        build_algorithm(cfg, n_actions=7, action_spec=Categorical(n=9, shape=(3,)))
    with pytest.raises(ValueError, match="one-hot.*categorical_actions=True"):
        build_algorithm(cfg, action_spec=OneHot(n=9, shape=(3, 9)))
    with pytest.raises(ValueError, match="must be a torchrl.data.Categorical.*Unbounded"):
        build_algorithm(cfg, action_spec=Unbounded((3, 2)))
    with pytest.raises(ValueError, match="has no entry"):
        build_algorithm(cfg, action_spec=Composite(other=Categorical(n=3, shape=(2,))))


# --------------------------------------------------------------------------- CommunicationLoss, time dim
def comm_rollout(steps: int = 5):
    cfg = AlgorithmConfig.preset("att_message", **SMALL)
    env = MultiTargetTrackingEnv(batch_size=(2,), seed=0, n_uavs=5, n_targets=4, msg_dim=6, map_size=800.0)
    mods = build_algorithm(cfg, n_actions=7, seed=0)
    torch.manual_seed(0)
    with torch.no_grad():
        td = env.rollout(steps, mods.policy)  # [2, T], time dim named "time"
    return mods, td


def test_rollout_next_action_is_the_shifted_action():
    mods, td = comm_rollout()
    loss = CommunicationLoss.from_modules(mods, next_action="rollout")
    a_next, valid = loss.rollout_next_action(td)
    a = td[K.ACTION]
    assert torch.equal(a_next[:, :-1], a[:, 1:]) and valid[:, :-1].all() and not valid[:, -1].any()
    # an episode end at t: the next root is a new episode, so t is not a sender
    td[("next", "done")][1, 2] = True
    _, valid = loss.rollout_next_action(td)
    assert not valid[1, 2] and valid[0, 2] and valid[1, 1]
    # time as the first batch dim, found by its name
    a_t, v_t = loss.rollout_next_action(td.transpose(0, 1))
    assert torch.equal(a_t, a_next.transpose(0, 1)) and torch.equal(v_t, valid.transpose(0, 1))
    with pytest.raises(ValueError, match=r"time dimension, batch \[\*B, T\]"):
        loss.rollout_next_action(td[0, 0])


def test_rollout_mode_equals_stored_on_the_shifted_actions():
    mods, td = comm_rollout()
    rollout = CommunicationLoss.from_modules(mods, next_action="rollout")
    stored = CommunicationLoss.from_modules(mods, next_action="stored")
    a_next, valid = rollout.rollout_next_action(td)
    ref = td.clone()
    ref.set(("next", *K.ACTION), a_next)
    ref.set(K.NEXT_ACTION_VALID, valid.unsqueeze(-1))
    out = rollout(td)
    want = stored(ref)
    for key in ("loss_communication", "objective", "n_receivers", "num_senders"):
        torch.testing.assert_close(out[key], want[key])
    assert int(out["num_senders"]) == 2 * 4 * 5  # T - 1 steps of 2 swarms x 5 senders
    grads = torch.autograd.grad(out["loss_communication"], list(mods.comm_net.parameters()))
    want_grads = torch.autograd.grad(want["loss_communication"], list(mods.comm_net.parameters()))
    for g, w in zip(grads, want_grads, strict=True):
        torch.testing.assert_close(g, w)
    assert K.ACTION in rollout.in_keys and ("next", *K.ACTION) not in rollout.in_keys


# --------------------------------------------------------------------------- keys and the end-to-end path
def test_the_losses_read_the_modules_keys():
    mods = build_algorithm(AlgorithmConfig.preset("att_message", **SMALL), keys=VIEW_KEYS)
    q = ActionValueLoss(mods.actor, mods.qvalue)
    c = CommunicationLoss(mods.communicator, mods.actor, mods.qvalue, next_action="rollout")
    for loss in (q, c):
        assert VIEW_OWN in loss.in_keys and VIEW_ENTITIES in loss.in_keys and K.MESSAGES in loss.in_keys
        assert K.OBS_BOUNDARY not in loss.in_keys and ("next", *VIEW_OWN) in loss.in_keys
    with pytest.raises(TypeError, match="must be a TensorDictModule"):
        ActionValueLoss(mods.action_net, mods.qvalue)  # a raw network: wrap it (make_actor)
    with pytest.raises(ValueError, match="sample the action"):
        ActionValueLoss(mods.actor.module[0], mods.qvalue)  # logits only, no action


def test_foreign_env_example_runs():
    ex = load_example("att_message_on_foreign_env")
    out = ex.main(steps=5, n_agents=5, batch=2)
    assert out["steps"] == 5 and out["n_actions"] == 5 and math.isfinite(out["mean_return"])
    assert 0 < out["message_abs_max"] <= 1.0  # tanh-bounded, and actually sent


def test_example_training_loop_on_a_non_vmas_env():
    """The VMAS example's train() (collector, replay, both losses) on the foreign CoverEnv."""
    cover = load_example("att_message_on_foreign_env")
    vmas = load_example("att_message_vmas")  # imports without VMAS; only VmasEnv(...) needs it
    torch.manual_seed(0)
    env = cover.make_env(n_agents=4, n_landmarks=3, batch=4, max_steps=6, msg_dim=8)
    assert module_dims(env) == {"boundary_dim": 2, "target_dim": 2}
    mods, log = vmas.train(env, updates=4, per_batch=2, steps=6, msg_dim=8)
    assert mods.action_net.n_actions == 5 and len(log) == 2
    for row in log:
        for key in ("loss_qvalue", "loss_actor", "loss_communication", "reward"):
            assert math.isfinite(float(row[key])), key
    assert float(log[-1]["num_senders"]) > 0  # Eq. 22 had senders with receivers' next actions


def test_kit_transforms_compose_with_check_env_specs():
    ex = load_example("att_message_on_foreign_env")
    env = ex.make_env(n_agents=4, n_landmarks=3, batch=2, max_steps=4, msg_dim=5)
    check_env_specs(env)
    assert isinstance(env.transform, Compose)
    spec = env.observation_spec
    assert spec[K.NEIGHBOURS].shape == (2, 4, 4) and spec[K.MESSAGES].shape == (2, 4, 5)
    assert spec[VIEW_ENTITIES].shape == (2, 4, 3, 2) and spec[VIEW_OWN].shape == (2, 4, 2)
