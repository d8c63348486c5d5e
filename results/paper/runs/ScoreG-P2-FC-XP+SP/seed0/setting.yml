seed: 0
name: ScoreG-P2-FC-XP+SP
game: ScoreG
env_id: ScoreG-v0
n_agents: 2
network: fc
regime: xpsp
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
  source: Table 1
  ls:
  - 0.598
  - 0.01
  cross_sr:
  - 0.968
  - 0.005
  self_sr:
  - 0.968
  - 0.002
description: ''
