seed: 0
name: ScoreG-P3-FC-XP
game: ScoreG
env_id: ScoreG-v0
n_agents: 3
network: fc
regime: xp
variant: null
seeds:
- 0
budget: 8000000
eval_every: 200000
eval_episodes: 200
checkpoint_every: 200000
stop_cross_sr: 0.95
hyperparams:
  message_explore_steps: 1500000
env_kwargs: {}
eval_env_kwargs: {}
conf_entry: null
rounds: sequential
evaluation: {}
conditions: []
paper: {}
description: ''
