# The experiments of "From Grunts to Lexicons: Emergent Language from Cooperative Foraging" as
# one suite (scripts/reproduce.py; format: sb3_foraging/suite/settings.py).
#
# - A setting is named as the paper names it: [game]-P[n]-[network]-[regime][-variant].
# - budget: env steps PER AGENT (the population trains n * budget learner env steps). The paper
#   trains ~2e8 (ScoreG) to ~1e9 (TemporalG) env steps; the budgets here are what our defaults
#   need: ScoreG N=3 XP reached Cross-SR 0.95 at 1.65e7 population env steps (5.5e6 per agent),
#   N=2 XP at 1.46e7 / 1.52e7 (7.3e6 / 7.6e6 per agent); budgets of the larger populations,
#   the networks and TemporalG are first guesses, to be revised from the runs.
# - hyperparams / env_kwargs go over the hyperparams/rppo.yml entry of the game's env id (the
#   ScoreG-v0 / TemporalG-v0 defaults), as -params / --env-kwargs do.
# - paper: the paper's numbers, [mean, std] or a single value, with the table or figure they come
#   from; a metric "m@tag" is measured under the test-time condition whose report tag is "tag".

defaults:
  seeds: [0, 1, 2]
  budget: 6.0e6
  eval_every: 200000         # env steps per agent between points of the Cross-SR curve
  eval_episodes: 100         # per ordered pair, held-out test scores, deterministic policies
  checkpoint_every: 200000   # env steps per agent between checkpoints
  evaluation:                # the final report: analysis.report.evaluate_run
    n_episodes: 1000         # per ordered pair, as the paper's 1,000 test episodes
    decoding: true           # 3,500 train / 1,500 test message chains, 3 seeds

games:
  ScoreG: ScoreG-v0
  TemporalG: TemporalG-v0

settings:
  # ---------------------------------------------------------------- Table 1 (tab:method_comparison)
  ScoreG-P2-FC-XP:
    budget: 8.0e6
    # the paper's text reads the same Self-SR as "a drop of 6 %" (0.987 -> ~0.93); its table gives 0.065
    paper: {source: "Table 1 (its text: Self-SR 'a drop of 6%')", ls: [0.215, 0.002], cross_sr: [0.987, 0.002], self_sr: [0.065, 0.054]}
  ScoreG-P2-FC-XP+SP:
    budget: 8.0e6
    paper: {source: "Table 1", ls: [0.598, 0.010], cross_sr: [0.968, 0.005], self_sr: [0.968, 0.002]}
  ScoreG-P3-FC-XP:
    budget: 6.0e6
    # message ablations (zero / noise tokens) and the both-scores-high episodes of the implicit-
    # communication comparison (Inv-Com)
    conditions:
      - {message_ablation: zero}
      - {message_ablation: noise}
      - {score_split: hard}
    paper:
      source: "Table 1; Table S (tab:vocab_comparison) for topsim and IC at vocabulary 4; Fig. ablation_all for split-hard"
      ls: [0.527, 0.036]
      cross_sr: [0.977, 0.007]
      self_sr: [0.944, 0.018]
      topsim: [0.311, 0.111]
      ic: [0.966, 0.017]
      cross_sr@split-hard: 0.85
      mean_length_success@split-hard: 6

  # ---------------------------------------------------------------- population size (Fig. comparison)
  ScoreG-P3-FC-XP+SP: {}
  ScoreG-P6-FC-XP: {}
  ScoreG-P6-FC-XP+SP: {}
  ScoreG-P9-FC-XP: {}
  ScoreG-P9-FC-XP+SP: {}
  ScoreG-P12-FC-XP: {}
  ScoreG-P12-FC-XP+SP: {}
  ScoreG-P15-FC-XP: {}
  ScoreG-P15-FC-XP+SP: {}

  # ---------------------------------------------------------------- social networks, N=15 (Fig. ring_ls_sr)
  ScoreG-P15-Ring-XP: {}
  ScoreG-P15-Ring-XP+SP: {}
  ScoreG-P15-Clq-XP: {}
  ScoreG-P15-Clq-XP+SP: {}
  ScoreG-P15-WS-XP: {}
  ScoreG-P15-WS-XP+SP: {}
  ScoreG-P15-LRC-XP: {}
  ScoreG-P15-LRC-XP+SP: {}

  # ---------------------------------------------------------------- TemporalG (tab:temporal_order_performance)
  TemporalG-P3-FC-XP:
    budget: 1.7e7
    # the TemporalG-v0 defaults: ScoreG's token exploration, lr 5e-4 and own token, gamma 1.0
    # (with gamma 0.99 the agents stopped lifting and sat at Cross-SR 0) and range 4 for the first
    # 37 % of the budget, then the paper's range 1 (docs/plateau.md, TemporalG)
    # silence: no token arrives at all, so zero -> silence is what a token's arrival is worth (the
    # partner is next to me) and as-trained -> zero what its content is worth
    conditions:
      - {message_ablation: zero}
      - {message_ablation: noise}
      - {message_ablation: silence}
    paper: {source: "Table S (tab:temporal_order_performance)", ls: [0.336, 0.012], cross_sr: [0.975, 0.003], self_sr: [0.962, 0.006]}

  # ---------------------------------------------------------------- implicit communication (Fig. ablation_all)
  # Inv-NoCom has no channel at all, so the guess (~0.5 on both-high episodes) is its ceiling and a
  # short budget suffices (seeds 0 / 1: flat at 0.52 from 0.8e6 per agent). Vis-NoCom can signal by
  # moving, and a signal can take as long to form as the language did: the talking population's
  # curve was as flat until 3.4e6-4.1e6 per agent, so it gets the talking population's budget.
  ScoreG-P3-FC-XP-InvNoCom:
    description: "no talk, partner invisible"
    budget: 2.0e6
    env_kwargs: {talk: false}
    conditions: [{score_split: hard}]
    paper: {source: "Fig. ablation_all (both scores high)", cross_sr@split-hard: 0.40, mean_length_success@split-hard: 5}
  ScoreG-P3-FC-XP-VisNoCom:
    description: "no talk, partner visible"
    budget: 6.0e6
    env_kwargs: {talk: false, partner_visible: true}
    conditions: [{score_split: hard}]
    paper: {source: "Fig. ablation_all (both scores high)", cross_sr@split-hard: 0.60, mean_length_success@split-hard: 6}
  TemporalG-P3-FC-XP-Grid8:
    description: "8x8 TemporalG, fixed duration 6 (Inv-Com)"
    budget: 1.7e7
    env_kwargs: {grid_size: 8, max_steps: 40}
    paper: {source: "Table S (tab:tempg_8x8_ablate), fixed duration 6", cross_sr: [0.980, 0.035], mean_length_success: [23.990, 0.618]}
  TemporalG-P3-FC-XP-Grid8InvNoCom:
    description: "8x8 TemporalG, fixed duration 6, no talk, partner invisible"
    budget: 1.7e7
    env_kwargs: {talk: false, grid_size: 8, max_steps: 40}
    paper: {source: "Table S (tab:tempg_8x8_ablate), fixed duration 6", cross_sr: [0.728, 0.155], mean_length_success: [28.716, 2.341]}
  TemporalG-P3-FC-XP-Grid8VisNoCom:
    description: "8x8 TemporalG, fixed duration 6, no talk, partner visible"
    budget: 1.7e7
    env_kwargs: {talk: false, partner_visible: true, grid_size: 8, max_steps: 40}
    paper: {source: "Table S (tab:tempg_8x8_ablate), fixed duration 6", cross_sr: [0.939, 0.093], mean_length_success: [24.516, 0.307]}

  # ---------------------------------------------------------------- vocabulary size (tab:vocab_comparison)
  ScoreG-P3-FC-XP-Vocab8:
    env_kwargs: {vocab_size: 8}
    paper: {source: "Table S (tab:vocab_comparison)", topsim: [0.352, 0.032], ic: [0.902, 0.056], self_sr: [0.880, 0.057], cross_sr: [0.975, 0.003]}
  ScoreG-P3-FC-XP-Vocab16:
    env_kwargs: {vocab_size: 16}
    paper: {source: "Table S (tab:vocab_comparison)", topsim: [0.309, 0.052], ic: [0.954, 0.030], self_sr: [0.933, 0.030], cross_sr: [0.978, 0.001]}
  ScoreG-P3-FC-XP-Vocab32:
    env_kwargs: {vocab_size: 32}
    paper: {source: "Table S (tab:vocab_comparison)", topsim: [0.251, 0.034], ic: [0.954, 0.031], self_sr: [0.931, 0.031], cross_sr: [0.977, 0.001]}

groups:
  table1: [ScoreG-P2-FC-XP, ScoreG-P2-FC-XP+SP, ScoreG-P3-FC-XP]
  popsize: [ScoreG-P2-FC-XP, ScoreG-P2-FC-XP+SP, ScoreG-P3-FC-XP, ScoreG-P3-FC-XP+SP, ScoreG-P6-FC-XP,
            ScoreG-P6-FC-XP+SP, ScoreG-P9-FC-XP, ScoreG-P9-FC-XP+SP, ScoreG-P12-FC-XP, ScoreG-P12-FC-XP+SP,
            ScoreG-P15-FC-XP, ScoreG-P15-FC-XP+SP]
  networks: [ScoreG-P15-Ring-XP, ScoreG-P15-Ring-XP+SP, ScoreG-P15-Clq-XP, ScoreG-P15-Clq-XP+SP, ScoreG-P15-WS-XP,
             ScoreG-P15-WS-XP+SP, ScoreG-P15-LRC-XP, ScoreG-P15-LRC-XP+SP, ScoreG-P15-FC-XP, ScoreG-P15-FC-XP+SP]
  temporal: [TemporalG-P3-FC-XP]
  implicit: [ScoreG-P3-FC-XP, ScoreG-P3-FC-XP-InvNoCom, ScoreG-P3-FC-XP-VisNoCom, TemporalG-P3-FC-XP-Grid8,
             TemporalG-P3-FC-XP-Grid8InvNoCom, TemporalG-P3-FC-XP-Grid8VisNoCom]
  ablations: [ScoreG-P3-FC-XP, ScoreG-P3-FC-XP-Vocab8, ScoreG-P3-FC-XP-Vocab16, ScoreG-P3-FC-XP-Vocab32]
