seed: 0
name: TemporalG-P3-FC-XP
game: TemporalG
env_id: TemporalG-v0
n_agents: 3
network: fc
regime: xp
variant: null
seeds:
- 0
budget: 16666666
eval_every: 100000
eval_episodes: 200
checkpoint_every: 100000
stop_cross_sr: 0.95
hyperparams: {}
env_kwargs:
  own_message: true
  comm_range: 1
eval_env_kwargs: {}
conf_entry: null
rounds: sequential
evaluation: {}
conditions: []
paper: {}
description: ''
