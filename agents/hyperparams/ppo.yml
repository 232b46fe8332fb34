# PPO hyper-parameters per env id, in rl-baselines3-zoo's format (its
# hyperparams/ppo.yml): n_timesteps, policy, n_envs, normalize,
# policy_kwargs and env_kwargs, then the algorithm's own arguments.  One file
# for both trainers:
#   flagenv train --env flagenv/Reach-v0 --algo ppo            (agents/train.py)
#   python -m rl_zoo3.train --algo ppo --env flagenv/Reach-v0 --gym-packages flagenv \
#       --conf-file agents.hyperparams.ppo --num-threads 1    (the zoo)
# Zoo rules: policy_kwargs and normalize may be Python strings (the zoo evals
# them; agents/train.py parses them as literals), env_kwargs must be a YAML
# mapping, and every other key must be an argument of the algorithm.
#
# flagenv/Reach-v0 uses the env's own reward.  Its hold bonus is potential-
# based shaping, gamma*Phi(s') - Phi(s), so env_kwargs passes the learner's
# gamma to the env (agents/train.py also fills it in from `gamma` when it is
# missing); a mismatched gamma makes the bonus farmable again.
#
# normalize norm_obs: observation 0 is (target - x)/0.25 λ, so the tolerance
# band (0.05 λ) is already 0.2 wide; standardising still helps the policy
# resolve it (without normalisation and with the older distance/channel_length
# scale, 200k steps of PPO learned a bang-bang that chattered across the band
# and never held).  ent_coef 0.01 keeps the hover level explored.
flagenv/Reach-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  env_kwargs: {gamma: 0.99}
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

# Shuttle: not tuned or measured yet (same settings as Reach, longer horizon).
flagenv/Shuttle-v0:
  n_timesteps: 500000
  policy: MlpPolicy
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  env_kwargs: {gamma: 0.995}
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.001

# The stiffness modes (issue 11): the same task with the hairs' rigidity as the
# command (action_mode "stiffness": Fm at H = H_max; "both": height and the
# material's rigidity).  Keyed <env id>:<action mode>; agents/train.py picks
# them with --mode, the zoo through the conf modules
# agents.hyperparams.ppo_stiffness / ppo_both (each maps the env id to its
# entry).  The data paths are not set here (the shipped stiffness map and
# transient model are the default); pass stiffness_map / transient_model with
# --env-kwarg (flagenv train) or --env-kwargs (the zoo) to use other files.
# The hidden hair state is not observed: an MLP sees only the material's
# rigidity, its command and the last step's velocity (see recurrent_ppo.yml
# for the LSTM policy).  Measured on the synthetic test tables (not physics):
# 60k steps give a normalised score of 0.975 on 20 held-out seeds (the DP
# oracle = 1, the quasi-static bang-bang 0.80).  "both": not measured yet.
flagenv/Reach-v0:stiffness:
  n_timesteps: 60000
  policy: MlpPolicy
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  env_kwargs: {gamma: 0.99, action_mode: stiffness}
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

flagenv/Reach-v0:both:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  env_kwargs: {gamma: 0.99, action_mode: both}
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

# The 2-D steering tasks (issue 13 s.3; docs/steering.md "Agents").  The
# observations are already O(1) (pose.py); VecNormalize still standardises
# them and the reward (the progress term is 10 per λ, the costs ~1e-3 a step).
# gamma 0.995: a turn of half a circle takes ~90 steps at the channel centre.
# The hold bonus is potential-based shaping with the env's gamma, which
# env_kwargs passes (agents/train.py fills it in when missing).
flagenv/Navigate-v0:
  n_timesteps: 600000
  policy: MlpPolicy
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  env_kwargs: {gamma: 0.995}
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.005
  vf_coef: 0.5
  max_grad_norm: 0.5

# Transit: the same settings; the episode is longer (500 steps) and a side-wall
# contact ends it (-5), so gamma 0.995 and the same exploration.  The flow is
# observed (observe_flow=True in the registered id).
flagenv/Transit-v0:
  n_timesteps: 600000
  policy: MlpPolicy
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  env_kwargs: {gamma: 0.995}
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.005
  vf_coef: 0.5
  max_grad_norm: 0.5

# Navigate in the stiffness mode (action_mode "stiffness": each row's
# rigidity at the fixed height H = 1/8, MultiDiscrete([5, 5]); fidelity
# "quasistatic", the channel stiffness model): the height-mode settings.  The
# material follows its command with a 1 T lag and is observed, so an MLP sees
# the whole state.  Measured under the protocol (docs/steering.md, "Navigate
# in stiffness mode"): 1M steps a run, 5 runs: IQM score 0.964, success 96 %
# on the 50 held-out seeds (300k steps: one run, 60 % success).
flagenv/Navigate-v0:stiffness:
  n_timesteps: 1000000
  policy: MlpPolicy
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  env_kwargs: {gamma: 0.995, action_mode: stiffness}
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.005
  vf_coef: 0.5
  max_grad_norm: 0.5
