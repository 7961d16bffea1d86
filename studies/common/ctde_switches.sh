# Sourced by the run scripts: the `ctde` override set's switches spelled out, because
# studies/common/stream.sh starts from preset=quickstart (docs/training.md, "Presets and override
# sets", is the home of the set; this line must say the same: a test checks it).
# shellcheck disable=SC2034
ctde="env.boundary_obs_range=2000 algorithm.critic_peers=true trainer.lr_actor=3e-4 loss.comm.message_aux.coeff=20 loss.comm.message_aux.decoder=padded"
# preset=best's additions to $ctde, without its per-link GAT values (No-Comm has no GAT;
# uavcomm/conf/preset/best.yaml is the home of the preset).
search_demo="loss.action.demo_coeff=0.3 env.search_memory=true loss.action.demo_params.repulsion_weight=2"
search_demo="$search_demo loss.action.demo_params.tracking_repulsion=1 loss.action.demo_params.search_weight=1"
