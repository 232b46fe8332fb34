# SAC hyper-parameters per env id (continuous actions), in rl-baselines3-zoo's
# format (its hyperparams/sac.yml; see ppo.yml for the rules).  The zoo reads
# it with --algo sac --conf-file agents.hyperparams.sac.  Not tuned or
# measured beyond the tiny test runs.
flagenv/ReachContinuous-v0:
  n_timesteps: 50000
  policy: MlpPolicy
  n_envs: 1
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  env_kwargs: {gamma: 0.99}
  policy_kwargs: "dict(net_arch=[64, 64])"
  learning_rate: 0.0003
  buffer_size: 100000
  learning_starts: 1000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto

flagenv/ShuttleContinuous-v0:
  n_timesteps: 100000
  policy: MlpPolicy
  n_envs: 1
  normalize: false
  env_kwargs: {gamma: 0.995}
  policy_kwargs: "dict(net_arch=[64, 64])"
  learning_rate: 0.0003
  buffer_size: 200000
  learning_starts: 1000
  batch_size: 256
  tau: 0.005
  gamma: 0.995
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto

# The 2-D steering tasks (issue 13 s.3; docs/steering.md "Agents"), the
# continuous ids: Box(-1, 1, (2,)) row heights.  Not tuned: short trial runs
# only (see docs/steering.md for what was measured).
flagenv/NavigateContinuous-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 1
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  env_kwargs: {gamma: 0.995}
  policy_kwargs: "dict(net_arch=[64, 64])"
  learning_rate: 0.0003
  buffer_size: 200000
  learning_starts: 2000
  batch_size: 256
  tau: 0.005
  gamma: 0.995
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto

flagenv/TransitContinuous-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 1
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  env_kwargs: {gamma: 0.995}
  policy_kwargs: "dict(net_arch=[64, 64])"
  learning_rate: 0.0003
  buffer_size: 200000
  learning_starts: 2000
  batch_size: 256
  tau: 0.005
  gamma: 0.995
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
