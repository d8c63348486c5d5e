seed: 2
name: ScoreG-P3-FC-XP
game: ScoreG
env_id: ScoreG-v0
n_agents: 3
network: fc
regime: xp
variant: null
seeds:
- 2
budget: 4000000
eval_every: 200000
eval_episodes: 200
checkpoint_every: 200000
stop_cross_sr: 0.95
confirm_episodes: 1000
confirm_margin: 0.03
hyperparams:
  precision: fp32
  message_explore_steps: 750000
env_kwargs: {}
eval_env_kwargs: {}
conf_entry: null
rounds: sequential
evaluation: {}
conditions: []
paper: {}
description: ''
entry:
  n_timesteps: 10000000.0
  n_envs: 128
  policy: ForagingLstmPolicy
  n_steps: 32
  batch_size: 2048
  n_epochs: 8
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  clip_range_vf: 0.1
  normalize_advantage: true
  learning_rate: 0.0005125
  vf_coef: 0.5
  max_grad_norm: 0.5
  clip_per_head: true
  policy_kwargs: dict(optimizer_kwargs=dict(eps=1e-5), action_ent_coef=0.01372, message_ent_coef=0.0003506,
    value_grad_to_lstm=True)
  partner_experience: true
  precision: bf16
  message_explore: 1.0
  message_explore_steps: 1500000
  env_kwargs: dict(own_message=True)
