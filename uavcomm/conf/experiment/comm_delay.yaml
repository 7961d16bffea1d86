# @package _global_
# uavcomm-eval: the message delay sweep (beyond section 6.5): the policies run with
# env.msg_delay = k (c_t^i holds the neighbours' m_{t-1-k}) for k in comm_delay.delays on the
# training scenario; CSV + one 4-panel PNG against k.  Loss / error on top of a delay:
# experiment=comm_failure comm_failure.msg_delay=k.
experiment_name: comm_delay
episodes: 100
max_steps: 200
comm_delay:
  scenario: paper
  delays: [0, 1, 2, 4, 8]
