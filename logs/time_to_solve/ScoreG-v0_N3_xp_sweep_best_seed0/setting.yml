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
  learning_rate: 0.001684
  clip_range: 0.3
  message_explore_steps: 1000000
  policy_kwargs:
    optimizer_kwargs:
      eps: 1.0e-05
    action_ent_coef: 0.01
    message_ent_coef: 0.000775
    value_grad_to_lstm: true
env_kwargs: {}
eval_env_kwargs: {}
conf_entry: null
rounds: sequential
evaluation: {}
conditions: []
paper: {}
description: ''
