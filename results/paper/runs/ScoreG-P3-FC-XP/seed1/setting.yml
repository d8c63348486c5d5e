seed: 1
name: ScoreG-P3-FC-XP
game: ScoreG
env_id: ScoreG-v0
n_agents: 3
network: fc
regime: xp
variant: null
seeds:
- 0
- 1
- 2
budget: 6000000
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
conditions:
- message_ablation: zero
- message_ablation: noise
- score_split: hard
paper:
  source: Table 1; Table S (tab:vocab_comparison) for topsim and IC at vocabulary
    4; Fig. ablation_all for split-hard
  ls:
  - 0.527
  - 0.036
  cross_sr:
  - 0.977
  - 0.007
  self_sr:
  - 0.944
  - 0.018
  topsim:
  - 0.311
  - 0.111
  ic:
  - 0.966
  - 0.017
  cross_sr@split-hard: 0.85
  mean_length_success@split-hard: 6
description: ''
