train_config:
  agent: residual
  timesteps: 300000
  seed: 0
  n_envs: 4
  wind: titan
  start: random
  dispersions: titan
  truth: structural
  design_envs: 1
  out: runs/residual_design
  prior: expert-identify
  prior_kwargs: {}
  residual_scale: null
  prior_features: true
  hyperparams_file: /work/main/hyperparams/ppo.yml
  hyperparams:
    learning_rate: 0.0003
    clip_range: 0.2
    policy_kwargs: dict(log_std_init=-2.5, net_arch=dict(pi=[64, 64], vf=[64, 64]))
  env_kwargs: {}
  critic_warmup_steps: 20000
  critic_warmup_epochs: 10
  decision_interval: null
  features: null
  shaping_gamma: null
  shaping_weight: null
  eval_freq: 50000
  eval_episodes: 13
  checkpoint_freq: 25000
  resume: null
  vec_env: auto
  progress_bar: false
  tensorboard: true
  device: cpu
  torch_threads: 1
  verbose: 0
hyperparams:
  n_envs: 8
  n_timesteps: 500000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True}'
  n_steps: 1024
  batch_size: 256
  gamma: 0.999
  gae_lambda: 0.98
  learning_rate: 0.0003
  ent_coef: 0.0
  clip_range: 0.2
  n_epochs: 10
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: dict(log_std_init=-2.5, net_arch=dict(pi=[64, 64], vf=[64, 64]))
  env_kwargs:
    start: random
    wind: titan
    residual_scale: 0.5
resolved:
  env_id: TitanParafoilResidual-v0
  n_envs: 4
  n_timesteps: 300000
  policy: MlpPolicy
  normalize:
    norm_obs: true
    norm_reward: true
    gamma: 0.999
  env_kwargs:
    start: random
    wind: titan
    dispersions: titan
    truth: structural
  residual_scale: 0.5
  training_options:
    decision_interval: 1
    features: false
    shaping_gamma: null
    shaping_weight: 1.0
  vec_env: subproc
  train_seeds:
  - 0
  - 1
  - 2
  - 3
  eval_seeds:
  - 1000000
  - 1000001
  - 1000002
  - 1000003
  - 1000004
  - 1000005
  - 1000006
  - 1000007
  - 1000008
  - 1000009
  - 1000010
  - 1000011
  - 1000012
  eval_cells:
  - - 1.0
    - 1.0
  - - 0.8
    - 1.0
  - - 0.9
    - 1.0
  - - 0.95
    - 1.0
  - - 1.05
    - 1.0
  - - 1.1
    - 1.0
  - - 1.2
    - 1.0
  - - 1.0
    - 0.8
  - - 1.0
    - 0.9
  - - 1.0
    - 0.95
  - - 1.0
    - 1.05
  - - 1.0
    - 1.1
  - - 1.0
    - 1.2
versions:
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
  gymnasium: 1.4.0
  numpy: 2.4.6
resumed_from: null
segments:
- from_timestep: 0
  run_dir: runs/residual_design/residual_s0_20261221-013235
  ppo:
    learning_rate: 0.0003
    n_steps: 1024
    batch_size: 256
    n_epochs: 10
    gamma: 0.999
    gae_lambda: 0.98
    clip_range: 0.2
    clip_range_vf: null
    normalize_advantage: true
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    target_kl: null
  n_envs: 4
  seed: 0
  vec_env: subproc
  env:
    start: random
