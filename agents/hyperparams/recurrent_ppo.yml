# RecurrentPPO (sb3-contrib; rl-zoo3 calls it ppo_lstm) for the stiffness
# modes (issue 11): an LSTM policy, memory for the hairs' hidden state (the
# observation holds the material's rigidity and its command, not the hair
# shape).  Same format as ppo.yml; keys <env id>:<action mode>.
#   flagenv train --env flagenv/Reach-v0 --algo recurrent_ppo --mode stiffness   (agents/train.py)
#   python -m rl_zoo3.train --algo ppo_lstm --env flagenv/Reach-v0 --gym-packages flagenv \
#       --conf-file agents.hyperparams.recurrent_ppo_stiffness --num-threads 1   (the zoo)
# Data paths: pass stiffness_map / transient_model as env kwargs (see ppo.yml).
# Measured on the synthetic test tables (not physics): 40k steps give a
# normalised score of 0.989 on 20 held-out seeds (PPO at 60k: 0.975); the LSTM
# makes it ~5x slower per step than PPO.  "both": not measured yet.
flagenv/Reach-v0:stiffness:
  n_timesteps: 40000
  policy: MlpLstmPolicy
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  env_kwargs: {gamma: 0.99, action_mode: stiffness}
  policy_kwargs: "dict(net_arch=dict(pi=[64], vf=[64]), lstm_hidden_size=64, enable_critic_lstm=True)"
  n_steps: 128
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
  n_timesteps: 150000
  policy: MlpLstmPolicy
  n_envs: 8
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  env_kwargs: {gamma: 0.99, action_mode: both}
  policy_kwargs: "dict(net_arch=dict(pi=[64], vf=[64]), lstm_hidden_size=64, enable_critic_lstm=True)"
  n_steps: 128
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
