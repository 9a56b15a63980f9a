# PPO hyperparameters in rl-baselines3-zoo's format (hyperparameters/ppo.yml): one entry per env id.
# Read by agents.training.config (train.py) and by rl-zoo3; CLI flags (--n-envs, --timesteps, --hyperparams k=v) override.
#
# Episodes last ~800 control steps (dt = 0.1 s) and the reward is dominated by the terminal miss
# distance, hence gamma close to 1 (0.999^800 ~ 0.45) and long rollouts.
#
# env_kwargs go to the env (TitanParafoil-v0 options; for the residual also residual_scale).
# train.py sets start and wind from --start/--wind (defaults "random" and "titan", the values
# written here), so train.py and rl-zoo3 train the same task:
#   python -m rl_zoo3.train --algo ppo --env TitanParafoil-v0 --gym-packages titan_env \
#       --conf-file hyperparams/ppo.yml

TitanParafoil-v0:  # PPO from scratch: the env's own observation (15) and reward
  n_envs: 8
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 1024
  batch_size: 256
  gamma: 0.999
  gae_lambda: 0.98
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  n_epochs: 10
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: "dict(log_std_init=-1, ortho_init=True, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  env_kwargs:
    start: random
    wind: titan

TitanParafoilResidual-v0:  # residual on the SCvx expert: env observation + expert action (17)
  n_envs: 8
  n_timesteps: !!float 5e5
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 1024
  batch_size: 256
  gamma: 0.999
  gae_lambda: 0.98
  learning_rate: !!float 1e-4
  ent_coef: 0.0
  clip_range: 0.1
  n_epochs: 10
  max_grad_norm: 0.5
  vf_coef: 0.5
  # log_std_init=-3: std ~0.05 of the residual, i.e. ~0.025 on the brake command (residual_scale 0.5);
  # the last layer of the mean is zeroed by make_residual_ppo.
  policy_kwargs: "dict(log_std_init=-3, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  env_kwargs:
    start: random
    wind: titan
    residual_scale: 0.5
