seed: 1
name: TemporalG-P3-FC-XP
game: TemporalG
env_id: TemporalG-v0
n_agents: 3
network: fc
regime: xp
variant: null
seeds:
- 1
budget: 16666666
eval_every: 100000
eval_episodes: 200
checkpoint_every: 100000
stop_cross_sr: 0.95
hyperparams:
  comm_range_schedule: 4->3@0.3->2@0.36->1@0.42
env_kwargs:
  own_message: true
eval_env_kwargs: {}
conf_entry: null
rounds: sequential
evaluation: {}
conditions: []
paper: {}
description: ''
