# Best trial 6 of study 'speaker' (value 0.720337, 7 complete trials).
# Paste under hyperparams/rppo.yml; params: {'clip_range': 0.3, 'gae_lambda': 0.95, 'gamma': 0.99, 'learning_rate': 0.0016843908627147837, 'lr_schedule': 'constant', 'lstm_hidden_size': 128, 'message_ent_coef': 0.0007751652208558269, 'message_explore_steps': 1000000, 'n_epochs': 4, 'n_minibatches': 4, 'n_steps': 32, 'turn_rollouts': 1}
ScoreG-v0:
  n_timesteps: 10000000.0
  n_envs: 128
  policy: ForagingLstmPolicy
  n_steps: 32
  batch_size: 1024
  n_epochs: 4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.3
  clip_range_vf: 0.1
  normalize_advantage: true
  learning_rate: 0.001684
  vf_coef: 0.5
  max_grad_norm: 0.5
  clip_per_head: true
  policy_kwargs: dict(optimizer_kwargs=dict(eps=1e-5), action_ent_coef=0.01, message_ent_coef=0.0007752, value_grad_to_lstm=True, lstm_hidden_size=128)
  partner_experience: true
  precision: bf16
  message_explore: 1.0
  message_explore_steps: 1000000
  env_kwargs: dict(own_message=True)
  turn_timesteps: 4096
