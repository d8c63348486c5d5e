ScoreG-v0:
  n_timesteps: 3002368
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
  learning_rate: 0.0003348
  vf_coef: 0.5
  max_grad_norm: 0.5
  clip_per_head: true
  policy_kwargs: dict(optimizer_kwargs=dict(eps=1e-5), action_ent_coef=0.02572, message_ent_coef=0.0001294,
    value_grad_to_lstm=True, lstm_hidden_size=128)
  partner_experience: true
  precision: bf16
  message_explore: 1.0
  message_explore_steps: 1500000
  env_kwargs: dict(own_message=True)
  turn_timesteps: 4096
