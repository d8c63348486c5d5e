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
env_id: TemporalG-v0
seed: 0
network_seed: 0
env_kwargs:
  own_message: true
  comm_range: 1
algo: rppo
n_envs: 128
n_steps: 32
turn_timesteps: 4096
total_timesteps_per_agent: 17002496
steps_per_agent:
- 10907648
- 10895360
- 10891264
turns: 2653
wall_time_s: 9199.007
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
updated: '2026-12-25T04:24:16'
format_version: 1
