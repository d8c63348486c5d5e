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
confirm_episodes: 1000
hyperparams:
  comm_range_schedule: 1
  precision: fp32
env_kwargs:
  own_message: true
  comm_range: 1
  far_talk: 0.5
eval_env_kwargs: {}
conf_entry: null
rounds: sequential
evaluation: {}
conditions: []
paper: {}
description: ''
entry:
  n_timesteps: 17000000.0
  n_envs: 128
  policy: ForagingLstmPolicy
  n_steps: 32
  batch_size: 1024
  n_epochs: 4
  gamma: 1.0
  gae_lambda: 0.95
  clip_range: 0.1
  clip_range_vf: 0.1
  normalize_advantage: true
  learning_rate: 0.0005
  vf_coef: 0.5
  max_grad_norm: 0.5
  clip_per_head: true
  policy_kwargs: dict(optimizer_kwargs=dict(eps=1e-5), action_ent_coef=0.01, message_ent_coef=0.002,
    value_grad_to_lstm=True)
  partner_experience: true
  precision: bf16
  message_explore: 1.0
  message_explore_steps: 3000000
  env_kwargs: dict(own_message=True)
  comm_range_schedule: 4->1@0.37
