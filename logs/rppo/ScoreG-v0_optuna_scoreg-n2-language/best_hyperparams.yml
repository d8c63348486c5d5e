# Best trial 0 of study 'scoreg-n2-language' (value 0.97, 6 complete trials); params: {'action_ent_coef': 0.01372147272068837, 'clip_range': 0.2, 'gae_lambda': 0.95, 'gamma': 0.99, 'learning_rate': 0.0005125185245722086, 'lr_schedule': 'constant', 'lstm_hidden_size': 128, 'message_ent_coef': 0.00035057977288408573, 'message_explore_steps': 1500000, 'n_epochs': 8, 'n_minibatches': 2, 'n_steps': 32, 'turn_rollouts': 1}
# Train it with -conf <this file>, or with its sampled values over the entry: -params learning_rate:0.0005125 n_steps:32 batch_size:2048 n_epochs:8 clip_range:0.2 gamma:0.99 gae_lambda:0.95 turn_timesteps:4096 message_explore:1.0 message_explore_steps:1500000 'policy_kwargs:dict(optimizer_kwargs=dict(eps=1e-5), action_ent_coef=0.01372, message_ent_coef=0.0003506, value_grad_to_lstm=True, lstm_hidden_size=128)'
# (to keep it in hyperparams/rppo.yml, rename the key, e.g. to <env>-tuned, and pass --conf-entry)
# The sweep's flags, which the trial ran with too: {'env': 'ScoreG-v0', 'algo': 'rppo', 'n_timesteps': 3000000, 'objective': 'cross_sr', 'n_evaluations': 6, 'population_size': 2, 'regime': 'xp', 'network': 'fc', 'rounds': 'sequential', 'eval_episodes': 100}
ScoreG-v0:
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
  policy_kwargs: dict(optimizer_kwargs=dict(eps=1e-5), action_ent_coef=0.01372, message_ent_coef=0.0003506, value_grad_to_lstm=True, lstm_hidden_size=128)
  partner_experience: true
  precision: bf16
  message_explore: 1.0
  message_explore_steps: 1500000
  env_kwargs: dict(own_message=True)
  turn_timesteps: 4096
