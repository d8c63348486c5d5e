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
confirm_episodes: 1000
confirm_margin: 0.03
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
- message_ablation: silence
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
