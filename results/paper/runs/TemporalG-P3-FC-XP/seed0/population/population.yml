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
- 15491072
- 15478784
- 15470592
turns: 3771
wall_time_s: 13361.889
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
updated: '2026-12-25T11:53:32'
format_version: 1
