# PPO hyperparameters in rl-baselines3-zoo's format (hyperparameters/ppo.yml): one entry per env id.
# Read by agents.training.config (train.py) and by rl-zoo3; CLI flags (--n-envs, --timesteps, --hyperparams k=v) override.
#
# Episodes last ~800 control steps (dt = 0.1 s) and the env's reward is dominated by the terminal miss
# distance. The residual keeps gamma close to 1 (0.999^800 ~ 0.45); PPO from scratch decides every 5 control
# steps (~160 decisions an episode) and learns from potential-based shaping on the distance to the target,
# with a heavier touchdown-speed term.
#
# env_kwargs go to the env (TitanParafoil-v0 options; for the residual also residual_scale).
# train.py sets start and wind from --start/--wind (defaults "random" and "titan", the values
# written here), so train.py and rl-zoo3 train the same task:
#   python -m rl_zoo3.train --algo ppo --env TitanParafoil-v0 --gym-packages titan_env \
#       --conf-file hyperparams/ppo.yml

TitanParafoil-v0:  # PPO from scratch: target-relative features (10), a decision every 0.5 s, distance shaping
  # With decision_interval k one env step (n_timesteps, n_steps) is one decision = k control steps, and
  # gamma is per decision. shaping_gamma must equal gamma (Ng et al.'s F = gamma * Phi(s') - Phi(s)).
  n_envs: 32
  n_timesteps: !!float 4e6
  policy: 'MlpPolicy'
  normalize: "{'norm_obs': True, 'norm_reward': True}"
  n_steps: 256
  batch_size: 512
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  ent_coef: 0.0
  clip_range: 0.2
  n_epochs: 10
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: "dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))"
  # the training options (agents.learned.TrainingOptions; train.py --decision-interval/--features/
  # --shaping-gamma/--shaping-weight override them); rl-zoo3 applies the same wrapper to each env
  env_wrapper:
    - titan_env.wrappers.with_training_options:
        decision_interval: 5
        features: true
        shaping_gamma: 0.99
        shaping_weight: 1.0
  # The touchdown-speed weight of the training reward is 2 s/m instead of the env's 0.1 (the evaluation
  # flies the env's default reward): PPO learns to hold the brakes into touchdown, as the expert does.
  env_kwargs:
    start: random
    wind: titan
    reward:
      touchdown_speed: 2.0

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
