"""One seeded run shows learning: Att-Message beats a uniformly random policy on a small scenario.

The run uses the quickstart preset's learning switches (``td_target=mode``, a soft target update
every update with lr^- = 0.02, entropy bonus 0.05): with Table 2's target schedule (interval 100)
this budget is too short to learn reliably (measured: 1 of 3 seeds below the bar on the commit
before the learner-speed work, 3 of 3 after it, from float-level differences alone), while with
the quickstart switches seeds 0, 1 and 2 all clear it.
"""

from __future__ import annotations

from uavcomm.envs import TrackingConfig
from uavcomm.evaluation.episodes import evaluate_policy
from uavcomm.modules import AlgorithmConfig
from uavcomm.training.config import LoggerConfig, TrainConfig
from uavcomm.training.loop import train
from uavcomm.training.start import make_env


def test_att_message_learns_to_beat_random(tmp_path):
    env = TrackingConfig(n_uavs=4, n_targets=4, map_size=1000.0, max_steps=50)
    alg = AlgorithmConfig(
        name="att_message",
        hidden_sizes=[64, 32],
        encoder_hidden_sizes=[32],
        code_dim=32,
        gat_dim=32,
        critic_hidden_sizes=[64],
        msg_dim=16,
    )
    cfg = TrainConfig.from_dict(
        {
            "env": env,
            "algorithm": alg,
            "logger": LoggerConfig(kind="none"),
            "threads": 1,
            "trainer": {
                "num_envs": 8,
                "episodes": 96,
                "updates_per_env_step": 0.5,
                "warmup_agent_steps": 500,
                "eval_episodes": 32,
                "progress": False,
                "checkpoint_every": 10_000,
                "checkpoint_replay": False,
                "lr_actor": 1e-3,
                "lr_comm": 5e-4,
            },
            "replay": {"capacity": 50_000, "comm_sampling": "swarms"},
            "loss": {
                "action": {
                    "actor_objective": "expected",
                    "target": "mode",
                    "target_update_interval": 1,
                    "target_update_rate": 0.02,
                    "entropy_coeff": 0.05,
                },
                "comm": {"score_baseline": True},
            },
        }
    )
    summary = train(cfg, tmp_path)
    random = evaluate_policy(None, make_env(cfg), 32, seed=cfg.seed + 10_000)
    # deterministic evaluation over the same 32 seeded episodes
    assert summary["eval_coverage"] > random["coverage"] + 0.05, (summary, random)
    assert summary["eval_avg_reward"] > random["avg_reward"], (summary, random)
