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
seed: 2
network_seed: 2
env_kwargs:
  own_message: true
algo: rppo
n_envs: 128
n_steps: 32
turn_timesteps: 4096
total_timesteps_per_agent: 4001792
steps_per_agent:
- 2613248
- 2613248
- 2609152
turns: 636
wall_time_s: 4122.472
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
triggers: {}
updated: '2026-12-25T12:02:12'
format_version: 1
