# PPO hyper-parameters per env id, laid out like rl-baselines3-zoo
# (hyperparams/ppo.yml there): n_timesteps, policy, n_envs, normalize,
# policy_kwargs and env_kwargs, then the algorithm's own arguments.
#
# env_kwargs hold_bonus: 0.0 -- with the env's default hold_bonus (0.1 per
# step inside the tolerance) the return-optimal policy found by the oracle
# (agents/oracle.py) does not reach and hold: it dithers in and out of the
# tolerance band to collect the per-step bonus until the time limit
# (oracle return ~36 against ~13 for reach-and-hold on the same seeds).  The
# Reach task is meant as a time- and energy-optimal reach-and-hold, so the
# default agent trains and is scored with the bonus off; success (holding
# for hold_beats) still pays success_bonus and ends the episode.
#
# normalize norm_obs: the tolerance (0.05 λ) is 1.7% of observation 0's
# range; standardising it lets the policy resolve it (without it, 200k steps
# of PPO learned a 0/4 bang-bang that chatters across the band and never
# holds: 0% success).  ent_coef 0.01 keeps the hover level explored.
# hold_shaping (agents.train.HoldShaping, potential-based, training only) is
# available but not needed here: 0.992 with it, 0.995 without (200k steps).
flagenv/Reach-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  env_kwargs: "dict(hold_bonus=0.0)"
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5

flagenv/Shuttle-v0:
  n_timesteps: 500000
  policy: MlpPolicy
  n_envs: 8
  normalize: "{'norm_obs': False, 'norm_reward': True}"
  env_kwargs: "dict()"
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.001
