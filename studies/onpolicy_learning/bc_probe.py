"""Question: can the on-policy learner's network hold a hand-written controller's policy at all?

    python studies/onpolicy_learning/bc_probe.py learner=mappo env.search_memory=true \\
        env.search_share=neighbours learner.message=boundary learner.msg_dim=6 learner.link_values=true \\
        --expert reference_search --rounds 8 --out runs/onpolicy/bc_reference_search_s0

Behaviour cloning (DAgger) of a controller into the recurrent policy of ``learner=mappo`` (the
overrides are ``uavcomm-train``'s): no reward, no critic, no PPO.  Round 0 rolls the controller out
on ``learner.num_envs`` swarms; every later round rolls out the clone (argmax, the mode every table
evaluates) and labels every UAV-step with the controller's action.  After each round the clone is
trained by cross-entropy on everything collected so far, over the learner's BPTT chunks (the same
unroll as PPO's: the GRU and, with learned messages, the channel with gradient), then evaluated
(argmax coverage on the validation stream).  If the clone reaches the controller, the network and
its inputs can hold that policy, and what PPO misses is found by RL, not held by the network.
With ``--ppo-iterations N`` the clone is then trained by the learner's own PPO iterations (the
reward, the critic; the first ``--critic-warmup`` iterations train the critic alone, π frozen, at
``--ppo-lr``): does RL improve on a policy as good as the controller?  Writes ``bc.jsonl`` (one line
per round or PPO iteration), the clone as ``clone.pt`` and the final policy as ``policy.pt``
(on-policy policy files: ``evaluate.py`` reads them).  ``--clone PATH`` skips the rounds and
fine-tunes a saved clone (the same network overrides; the env's may differ, e.g. its reward).
The last printed line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, set_interaction_type
from torchrl.envs.utils import step_mdp

from uavcomm import keys as K
from uavcomm.envs import MultiTargetTrackingEnv
from uavcomm.evaluation.loaded_policy import SEARCH_REFERENCE
from uavcomm.evaluation.reference import REFERENCE_CONTROLLERS, ReferenceController
from uavcomm.formats.onpolicy import read_onpolicy_file, save_onpolicy_policy
from uavcomm.modules.recurrent import RNN_STATE, RNN_STATE_PREV
from uavcomm.onpolicy.learner import OnPolicyLearner
from uavcomm.training.onpolicy_loop import compose_onpolicy, evaluate_learner

#: the controller's action of a UAV-step (the label)
EXPERT = (K.AGENTS, "expert_action")


@torch.no_grad()
def collect(learner: OnPolicyLearner, expert, expert_acts: bool) -> TensorDictBase:
    """One episode of every swarm, ``[B, T]`` steps as the learner keeps them plus the label: the
    expert's action from the same observation.  ``expert_acts``: the expert flies (round 0), else
    the clone does (argmax); the clone's messages are sent either way (they are its own)."""
    env = learner.env
    td = env.reset()
    steps = []
    with set_interaction_type(InteractionType.DETERMINISTIC):
        for _ in range(env.cfg.max_steps):
            h_prev = td.get(RNN_STATE, None)
            if h_prev is None:
                h_prev = learner.net.initial_state((*env.batch_size, env.n), learner.device)
            td.set(RNN_STATE_PREV, h_prev)
            td = learner.actor(td)
            label = expert(td.select(*expert.in_keys).clone(False)).get(K.ACTION)
            if expert_acts:
                td.set(K.ACTION, label)
            td = env.step(td)
            kept = learner._keep(td)
            kept.set(EXPERT, label)
            steps.append(kept)
            td = step_mdp(td, keep_other=True)
    return torch.stack(steps, dim=1)


def clone_epochs(learner: OnPolicyLearner, data: TensorDictBase, epochs: int, optim) -> float:
    """``epochs`` passes of cross-entropy over the chunks of ``data`` ``[B, T]``; the mean loss."""
    cfg = learner.cfg
    b, t = data.batch_size
    chunks = data.reshape(b, t // cfg.chunk, cfg.chunk).reshape(-1, cfg.chunk)
    n = chunks.batch_size[0]
    mb = max(1, min(n, round(cfg.minibatch / (cfg.chunk * learner.env.n))))
    total, count = 0.0, 0
    for _ in range(epochs):
        order = torch.randperm(n, device=learner.device)
        for start in range(0, n - mb + 1, mb):
            batch = chunks[order[start : start + mb]].clone(False)
            logits = learner.unroll(batch).get(K.LOGITS)  # [C, T, n, N_a]
            loss = torch.nn.functional.cross_entropy(logits.flatten(0, -2), batch.get(EXPERT).flatten())
            optim.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(learner.net.parameters(), cfg.max_grad_norm)
            optim.step()
            total, count = total + loss.item(), count + 1
    return total / max(count, 1)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0], allow_abbrev=False)
    p.add_argument("overrides", nargs="*", default=["learner=mappo"], help="uavcomm-train overrides")
    p.add_argument(
        "--expert", default="reference_search", choices=[*REFERENCE_CONTROLLERS, "reference_search"]
    )
    p.add_argument("--rounds", type=int, default=8, help="DAgger rounds (round 0: the expert flies)")
    p.add_argument("--epochs", type=int, default=4, help="passes over all data after each round")
    p.add_argument("--eval-episodes", type=int, default=100)
    p.add_argument("--ppo-iterations", type=int, default=0, help="PPO iterations from the clone")
    p.add_argument("--critic-warmup", type=int, default=3, help="of those, the first with π frozen")
    p.add_argument("--ppo-lr", type=float, default=3e-4, help="the PPO phase's learning rate")
    p.add_argument("--eval-every", type=int, default=5, help="PPO iterations between evaluations")
    p.add_argument("--out", required=True, help="output directory (bc.jsonl, clone.pt, policy.pt)")
    p.add_argument("--clone", help="start from this clone.pt instead of cloning (the same overrides)")
    a = p.parse_args()
    cfg = compose_onpolicy(list(a.overrides))
    if (
        min(a.rounds, a.epochs, a.eval_episodes, a.eval_every) < 1
        or min(a.ppo_iterations, a.critic_warmup) < 0
    ):
        raise SystemExit(
            "--rounds, --epochs, --eval-episodes, --eval-every must be >= 1 (the PPO counts >= 0)"
        )
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    env_cfg = cfg.tracking_config()
    env = MultiTargetTrackingEnv(
        env_cfg, batch_size=(cfg.learner.num_envs,), device=cfg.device, seed=cfg.seed
    )
    learner = OnPolicyLearner(cfg.learner, env, seed=cfg.seed)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    log = Log(out / "bc.jsonl")
    meta = {"name": out.name, "bc": a.expert}  # with --clone: the expert of the clone's own run
    if a.clone:
        start_from(learner, a.clone)
        meta["clone"] = a.clone
    else:
        if a.expert == "reference_search":  # its tuned weights; it reads the env's search memory from o_B
            expert = ReferenceController(env_cfg, SEARCH_REFERENCE)
        else:
            expert = ReferenceController.named(a.expert, env_cfg)
        clone(learner, expert, env_cfg, a.rounds, a.epochs, a.eval_episodes, log)
        save_onpolicy_policy(learner.net, cfg.learner, env_cfg, out / "clone.pt", meta)
    if a.ppo_iterations:
        fine_tune(learner, env_cfg, a, log)
    save_onpolicy_policy(
        learner.net, cfg.learner, env_cfg, out / "policy.pt", {**meta, "ppo": a.ppo_iterations}
    )
    print(json.dumps({"expert": a.expert, "overrides": a.overrides, **log.last}))


class Log:
    """Prints each row and appends it to the JSONL file; ``last`` the last row."""

    def __init__(self, path: Path) -> None:
        self.path, self.last, self.t0 = path, {}, time.perf_counter()

    def __call__(self, row: dict) -> None:
        row["minutes"] = (time.perf_counter() - self.t0) / 60
        print(json.dumps(row), flush=True)
        with self.path.open("a") as f:
            f.write(json.dumps(row) + "\n")
        self.last = row


def clone(
    learner: OnPolicyLearner, expert, env_cfg, rounds: int, epochs: int, episodes: int, log: Log
) -> None:
    """The DAgger rounds: collect (the expert flies in round 0), label, clone on all data, evaluate."""
    optim = torch.optim.Adam(learner.net.parameters(), lr=learner.cfg.lr)
    data = None
    for r in range(rounds):
        new = collect(learner, expert, expert_acts=r == 0)
        data = new if data is None else torch.cat([data, new], 0)
        loss = clone_epochs(learner, data, epochs, optim)
        with torch.no_grad():  # the clone's argmax against the label on the round's first swarms
            guess = learner.unroll(new[:4].clone(False)).get(K.LOGITS).argmax(-1)
        log({
            "round": r, "swarms": data.batch_size[0], "loss": loss,
            # who flew: the expert in round 0, the clone after
            "rollout_coverage": float(new.get((K.NEXT, *K.COVERAGE)).float().mean()),
            "agreement": float((guess == new[:4].get(EXPERT)).float().mean()),
            "val_coverage": evaluate_learner(learner, env_cfg, episodes),
        })  # fmt: skip


def start_from(learner: OnPolicyLearner, path: str) -> None:
    """The weights of a saved clone, refused in one line when its network is not this one."""
    saved = read_onpolicy_file(path)["net"].state_dict()
    try:
        learner.net.load_state_dict(saved)
    except RuntimeError as e:
        raise SystemExit(f"--clone {path}: not a clone of this network ({str(e).splitlines()[0]})") from None


def fine_tune(learner: OnPolicyLearner, env_cfg, a: argparse.Namespace, log: Log) -> None:
    """PPO iterations from the clone: the critic alone for ``a.critic_warmup``, then both."""
    for group in learner.optim.param_groups:
        group["lr"] = a.ppo_lr
    for it in range(1, a.ppo_iterations + 1):
        warm = it <= a.critic_warmup
        learner.net.requires_grad_(not warm)  # π frozen while the critic learns the clone's values
        stats = learner.iteration()
        learner.net.requires_grad_(True)
        row = {
            "ppo_iteration": it,
            "critic_only": warm,
            "train_coverage": stats.coverage,
            "kl": stats.kl_approx,
        }
        if it % a.eval_every == 0 or it == a.ppo_iterations:
            row["val_coverage"] = evaluate_learner(learner, env_cfg, a.eval_episodes)
        log(row)


if __name__ == "__main__":
    main()
