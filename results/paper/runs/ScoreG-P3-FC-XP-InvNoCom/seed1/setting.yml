seed: 1
name: ScoreG-P3-FC-XP-InvNoCom
game: ScoreG
env_id: ScoreG-v0
n_agents: 3
network: fc
regime: xp
variant: InvNoCom
seeds:
- 0
- 1
- 2
budget: 2000000
eval_every: 200000
eval_episodes: 100
checkpoint_every: 200000
stop_cross_sr: null
hyperparams: {}
env_kwargs:
  talk: false
eval_env_kwargs: {}
conf_entry: null
rounds: sequential
evaluation:
  n_episodes: 1000
  decoding: true
conditions:
- score_split: hard
paper:
  source: Fig. ablation_all (both scores high)
  cross_sr@split-hard: 0.4
  mean_length_success@split-hard: 5
description: no talk, partner invisible
