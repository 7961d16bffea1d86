"""Issue 10 diagnostic: can π_a's network represent a better policy than RL finds for it?

    python studies/demonstrator/bc_probe.py [--rounds 4] [--swarms 64] [--epochs 3] [--seed 0]
    python studies/demonstrator/bc_probe.py --expert reference --message-source observation

Behaviour cloning (DAgger) of a hand-written controller into π_a of the ``ctde`` override set
(docs/training.md).  By default
the expert is ``reference_local``, which sees what No-Comm sees (its own o^i, no neighbour
information; coverage 0.615 on the common episodes), and the student is No-Comm's π_a.  With
``--message-source observation`` the student is Att-Message's π_a receiving the fixed grounded
messages s(o) (``algorithm.message_source=observation``: the sender's o_B, which holds its
position, and a summary of its targets), and ``--expert reference`` is the controller with its
privileged neighbour repulsion (0.691): can π_a, from its own o^i and those messages, act like a
controller that knows where its neighbours are?  Round 0 rolls out the controller; each later round rolls
out the cloned π_a (argmax) and labels every UAV-step with the controller's action (DAgger), and
π_a is trained by cross-entropy on everything collected so far.  No reward, no critic: the
question is only whether the network and the observation can hold a policy of that quality.
After every round: the argmax coverage on the common 100 episodes (seed 10000, as
``studies/common/evaluate.py``).  The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict

import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDict
from tensordict.nn import InteractionType, set_interaction_type

from uavcomm import keys as K
from uavcomm.conf import CONF_DIR
from uavcomm.envs import MultiTargetTrackingEnv, TrackingConfig
from uavcomm.evaluation import evaluate_policy
from uavcomm.evaluation.reference import ReferenceController
from uavcomm.formats.policy_file import export_policy
from uavcomm.modules import build_algorithm, env_overrides
from uavcomm.training.config import register_configs
from uavcomm.training.start import to_train_config

#: the ``ctde`` override set (docs/training.md, "Presets and override sets"; its 800-episode budget)
CTDE = [
    "preset=quickstart",
    "env.boundary_obs_range=2000",
    "algorithm.critic_peers=true",
    "trainer.lr_actor=3e-4",
    "loss.comm.message_aux.coeff=20",
    "loss.comm.message_aux.decoder=padded",
    "trainer.episodes=800",
]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=4, help="DAgger rounds (round 0: the controller acts)")
    p.add_argument("--swarms", type=int, default=64, help="swarms rolled out per round (200 steps each)")
    p.add_argument("--epochs", type=int, default=3, help="passes over the data after each round")
    p.add_argument("--batch", type=int, default=256, help="swarm-steps (n UAV-steps each) per gradient step")
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--episodes", type=int, default=100, help="evaluation episodes")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--expert", choices=("reference_local", "reference"), default="reference_local")
    p.add_argument(
        "--message-source",
        choices=("none", "observation", "learned"),
        default="none",
        help="none: No-Comm's pi_a; observation: Att-Message's pi_a with the fixed s(o) messages; "
        "learned: Att-Message's pi_a and pi_c, pi_c regressed onto s(o) (the ctde set's anchor)",
    )
    p.add_argument("--export", default=None, help="write the cloned policy to this policy file")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(args.seed)
    register_configs()
    with initialize_config_dir(version_base="1.3", config_dir=CONF_DIR):
        student = {
            "none": ["algorithm=no_comm"],
            "observation": ["algorithm.message_source=observation"],
            "learned": [],
        }[args.message_source]
        cfg = to_train_config(compose("train", overrides=[*CTDE, *student]))
        fixed = to_train_config(compose("train", overrides=[*CTDE, "algorithm.message_source=observation"]))
    env_cfg = TrackingConfig(**{**asdict(cfg.env), **env_overrides(cfg.algorithm)})  # msg_dim 0
    env = MultiTargetTrackingEnv(env_cfg, batch_size=(args.swarms,), seed=args.seed)
    modules = build_algorithm(
        cfg.algorithm, n_actions=env_cfg.n_actions, max_obs_targets=env.n_obs, seed=args.seed
    )
    # learned pi_c: its target is the fixed grounded message s(o) (what the padded anchor pulls to)
    anchor = None
    if args.message_source == "learned":
        anchor = build_algorithm(
            fixed.algorithm, n_actions=env_cfg.n_actions, max_obs_targets=env.n_obs, seed=args.seed
        ).communicator
    expert = ReferenceController(env_cfg, use_privileged_state=args.expert == "reference")
    actor, policy, comm = modules.actor, modules.policy, modules.communicator
    obs_keys = list(actor.in_keys)  # o^i, and with messages the received set
    params = list(modules.action_net.parameters())
    if anchor is not None:
        params += list(modules.comm_net.parameters())
    optim = torch.optim.Adam(params, lr=args.lr)
    eval_env = MultiTargetTrackingEnv(env_cfg, batch_size=(min(args.episodes, 100),), seed=10_000)
    data: list[TensorDict] = []
    history = []
    start = time.perf_counter()
    for rnd in range(args.rounds + 1):
        # collect: the controller acts in round 0, the clone (argmax) after; the controller labels
        td = env.reset()
        with torch.no_grad(), set_interaction_type(InteractionType.DETERMINISTIC):
            for _ in range(env_cfg.max_steps):
                label = expert(td.clone()).get(K.ACTION)
                step = td.select(*obs_keys).clone()
                step.set("label", label)
                if anchor is not None:
                    step.set("msg_target", anchor(td.select(*obs_keys).clone()).get(K.MESSAGE))
                data.append(step.reshape(-1))
                if comm is not None:  # the student's messages go out whoever acts
                    td = comm(td)
                td = td.set(K.ACTION, label) if rnd == 0 else actor(td)
                td = env.step_and_maybe_reset(td)[1]
        if rnd == 0 and args.rounds == 0:
            break
        # train: cross-entropy on every labelled UAV-step so far
        flat = torch.cat(data)
        steps, loss_sum = 0, 0.0
        for _ in range(args.epochs):
            for idx in torch.randperm(flat.shape[0]).split(args.batch):
                batch = flat[idx]  # [b] swarm-steps, n UAVs each
                out = actor(batch.select(*obs_keys).clone())
                logits = out.get(K.LOGITS).reshape(-1, env_cfg.n_actions)
                loss = torch.nn.functional.cross_entropy(logits, batch.get("label").reshape(-1))
                if anchor is not None:  # squared error summed over the components, as the anchor
                    msg = comm(batch.select(*obs_keys).clone()).get(K.MESSAGE)
                    loss = loss + (msg - batch.get("msg_target")).pow(2).sum(-1).mean()
                optim.zero_grad()
                loss.backward()
                optim.step()
                steps, loss_sum = steps + 1, loss_sum + loss.item()
        m = evaluate_policy(policy, eval_env, args.episodes, seed=10_000, deterministic=True)
        row = {
            "round": rnd,
            "uav_steps": int(flat.shape[0]) * env_cfg.n_uavs,
            "loss": round(loss_sum / max(steps, 1), 4),
            "coverage_argmax": round(m["coverage"], 4),
            "avg_reward": round(m["avg_reward"], 4),
            "minutes": round((time.perf_counter() - start) / 60, 2),
        }
        history.append(row)
        print(json.dumps(row), flush=True)
    ref = evaluate_policy(expert, eval_env, args.episodes, seed=10_000, deterministic=True)
    summary = {"expert": args.expert, "message_source": args.message_source}
    summary.update({"expert_coverage": round(ref["coverage"], 4), "rounds": history})
    if args.export:
        meta = {
            "bc_expert": args.expert,
            "bc_rounds": args.rounds,
            "bc_epochs": args.epochs,
            "seed": args.seed,
        }
        export_policy(modules, env_cfg, args.export, meta=meta)
        summary["export"] = args.export
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
