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
- 1
- 2
budget: 17000000
eval_every: 200000
eval_episodes: 100
checkpoint_every: 200000
stop_cross_sr: null
hyperparams:
  message_explore: 1.0
  message_explore_steps: 3000000
  learning_rate: 0.0005
  max_steps_schedule: 60->20@0.1:0.4
env_kwargs:
  own_message: true
eval_env_kwargs: {}
conf_entry: null
rounds: sequential
evaluation:
  n_episodes: 1000
  decoding: true
conditions:
- message_ablation: zero
- message_ablation: noise
paper:
  source: Table S (tab:temporal_order_performance)
  ls:
  - 0.336
  - 0.012
  cross_sr:
  - 0.975
  - 0.003
  self_sr:
  - 0.962
  - 0.006
description: ''
