seed: 2
name: ScoreG-P2-FC-XP
game: ScoreG
env_id: ScoreG-v0
n_agents: 2
network: fc
regime: xp
variant: null
seeds:
- 0
- 1
- 2
budget: 8000000
eval_every: 200000
eval_episodes: 100
checkpoint_every: 200000
stop_cross_sr: null
hyperparams: {}
env_kwargs: {}
eval_env_kwargs: {}
conf_entry: null
rounds: sequential
evaluation:
  n_episodes: 1000
  decoding: true
conditions: []
paper:
  source: 'Table 1 (its text: Self-SR ''a drop of 6%'')'
  ls:
  - 0.215
  - 0.002
  cross_sr:
  - 0.987
  - 0.002
  self_sr:
  - 0.065
  - 0.054
description: ''
