n_agents: 3
regime: xp
network: fc
network_edges:
- - 0
  - 1
- - 0
  - 2
- - 1
  - 2
env_id: ScoreG-v0
seed: 1
network_seed: 1
env_kwargs:
  own_message: true
  close_scores: 0.6
algo: rppo
n_envs: 128
n_steps: 32
turn_timesteps: 4096
total_timesteps_per_agent: 5001216
steps_per_agent:
- 5001216
- 5001216
- 5001216
turns: 1221
wall_time_s: 6521.974
agent_files:
- agent_0.zip
- agent_1.zip
- agent_2.zip
versions:
  sb3_foraging: 0.1.0
  stable_baselines3: 2.9.2
  sb3_contrib: 2.9.2
  torch: 2.13.0+cpu
  gymnasium: 1.4.0
  numpy: 2.4.6
  python: 3.11.7
  machine: AMD EPYC, 2 cores, bf16 native
triggers:
  close_scores: 2965504
updated: '2026-12-25T10:29:57'
format_version: 1
