# Sourced by the issue-10/14 run scripts: preset=ctde's switches spelled out, because
# scripts/issue10_stream.sh starts from preset=quickstart (uavcomm/conf/preset/ctde.yaml is the home
# of the preset; this line must say the same).
# shellcheck disable=SC2034
ctde="env.boundary_obs_range=2000 algorithm.critic_peers=true trainer.lr_actor=3e-4 loss.comm.message_aux.coeff=20 loss.comm.message_aux.decoder=padded"
