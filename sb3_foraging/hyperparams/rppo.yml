# ForagingRPPO (sb3-contrib RecurrentPPO + the paper's agent) hyperparameters, rl-baselines3-zoo
# format: one entry per env id, selected with --env (or --conf-entry NAME for a named variant).
#
# - n_timesteps is PER AGENT (a population of N trains N * n_timesteps learner env steps).
# - policy_kwargs is a zoo string, evaluated safely (sb3_foraging.utils.hyperparams.safe_eval).
# - lin_<x>: linear schedule from x to 0 over the agent's whole budget (not per turn).
# - The entropy term: ForagingRPPO runs with ent_coef = 1.0 and the policy weights the action and
#   message entropies separately (action_ent_coef / message_ent_coef in policy_kwargs).
# - turn_timesteps (optional): env steps per agent per turn; default one rollout (n_steps * n_envs).
#
# The "<env>-paper" entries hold the paper's PPO values (Table of hyperparameters) and stay
# unchanged; run them with  --conf-entry ScoreG-v0-paper. The plain "<env>" entries are the
# defaults: the paper's values, a training budget that fits one machine, and (ScoreG-v0,
# TemporalG-v0) partner_experience: True, the fastest reward-only setting of the controlled
# plateau experiments (docs/plateau.md): every agent also trains on every step its frozen
# snapshots played as the other learners' partners (an episode cut by the owner's update is kept
# as two fragments, the head bootstrapped with the owner's value at the cut), so each env step
# trains both seats, as the paper's simultaneous pair updates do.

ScoreG-v0-paper: &paper
  n_timesteps: !!float 2e8
  n_envs: 128
  policy: 'ForagingLstmPolicy'
  n_steps: 32
  batch_size: 1024
  n_epochs: 4
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.1
  clip_range_vf: 0.1
  normalize_advantage: True
  learning_rate: lin_2.5e-4
  vf_coef: 0.5
  max_grad_norm: 0.5
  # the paper's objective J_a + J_m: each head's ratio clipped on its own (False: SB3's joint clip)
  clip_per_head: True
  policy_kwargs: "dict(optimizer_kwargs=dict(eps=1e-5), action_ent_coef=0.01, message_ent_coef=0.002, value_grad_to_lstm=True)"

TemporalG-v0-paper:
  <<: *paper

IndividualG-v0-paper:
  <<: *paper

ScoreRG-v0-paper:
  <<: *paper

ScoreG-v0:
  <<: *paper
  n_timesteps: !!float 1e7
  partner_experience: True
  # bf16 autocast of the update (fp32 fallback on CPUs without bf16): same leader-probe curves,
  # 1.2x env steps/s at 1 thread (README speed table)
  precision: bf16
  # uniform token exploration annealed over each agent's first 1.5e6 env steps, the own previous
  # token as an input, a constant learning rate, and the paper's network. The PPO values are the
  # best trial of an Optuna study of the full game (N=2 XP, 3e6 env steps per agent, search space
  # "language"): 8 epochs of 2 minibatches, clip 0.2, more action and less message entropy.
  # ScoreG N=3 XP, fp32, seeds 0 / 1 / 2: off the plateau at 2.2e6 / 2.2e6 / 2.4e6 env steps per
  # agent (the previous defaults: 4.1e6 / 3.4e6 / 3.8e6); a first reading of Cross-SR 0.95 at
  # 9.0e6 / 1.14e7 env steps on seeds 0 / 1 (previously 1.65e7 / 1.56e7), confirmed on 1,000
  # episodes per pair at 1.08e7 on seed 0; the populations where seeds 1 and 2 stopped (1.14e7,
  # 1.5e7) confirm 0.960 and 0.954; N=2 XP confirmed 0.95 at 6.0e6 / 6.4e6 (previously a reading
  # at 7.2e6 / 8.0e6; docs/plateau.md).
  # Reward-only; the paper's network and schedule: ScoreG-v0-paper.
  message_explore: 1.0
  message_explore_steps: 1500000
  learning_rate: !!float 5.125e-4
  n_epochs: 8
  batch_size: 2048
  clip_range: 0.2
  policy_kwargs: "dict(optimizer_kwargs=dict(eps=1e-5), action_ent_coef=0.01372, message_ent_coef=0.0003506, value_grad_to_lstm=True)"
  env_kwargs: "dict(own_message=True)"

TemporalG-v0:
  <<: *paper
  n_timesteps: !!float 1.7e7
  partner_experience: True
  precision: bf16
  # ScoreG-v0's token exploration, constant learning rate and own token, plus no discount: with
  # gamma 0.99 a timeout at T_max 20 costs -0.83 and a wrong-order lift around step 9 -0.92, so
  # the agents learned to never lift and stayed at Cross-SR 0 (also with a T_max curriculum 60->20);
  # with gamma 1.0 both cost -1, an in-order lift earns its +0.05, and N=3 XP left 0 within 2e6
  # env steps (docs/plateau.md, TemporalG). Reward-only; the paper's values: TemporalG-v0-paper.
  gamma: 1.0
  message_explore: 1.0
  message_explore_steps: 3000000
  learning_rate: !!float 5e-4
  env_kwargs: "dict(own_message=True)"
  # tokens pass across the whole 5x5 grid (range 4) for each agent's first 37 % of n_timesteps
  # (6.3e6 env steps), then only between adjacent agents (the paper's range 1, where every
  # evaluation runs). At range 1 from the start no N=3 XP run went above Cross-SR 0.484 in up to
  # 9.2e6 per agent: the speakers knew the spawn time but said it only where no partner could hear.
  # At range 4 seed 0 reached 0.871 at 6.3e6 per agent, and went on at range 1 (docs/plateau.md,
  # TemporalG).
  comm_range_schedule: "4->1@0.37"

IndividualG-v0:
  <<: *paper
  n_timesteps: !!float 1e7

ScoreRG-v0:
  <<: *paper
  n_timesteps: !!float 1e7
