train_config:
  agent: ppo
  timesteps: 4000000
  seed: 4
  n_envs: null
  wind: titan
  start: random
  dispersions: titan
  truth: structural
  design_envs: 0
  out: runs/ppo_both
  prior: expert
  prior_kwargs: {}
  residual_scale: null
  prior_features: false
  hyperparams_file: /work/main/hyperparams/ppo.yml
  hyperparams: {}
  env_kwargs:
    reward:
      touchdown_speed: 2.0
  critic_warmup_steps: 0
  critic_warmup_epochs: 10
  decision_interval: null
  features: null
  shaping_gamma: null
  shaping_weight: null
  eval_freq: 200000
  eval_episodes: 13
  checkpoint_freq: 500000
  resume: null
  vec_env: auto
  progress_bar: false
  tensorboard: true
  device: cpu
  torch_threads: 1
  verbose: 0
hyperparams:
  n_envs: 32
  n_timesteps: 4000000.0
  policy: MlpPolicy
  normalize: '{''norm_obs'': True, ''norm_reward'': True}'
  n_steps: 256
  batch_size: 512
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: 0.0003
  ent_coef: 0.0
  clip_range: 0.2
  n_epochs: 10
  max_grad_norm: 0.5
  vf_coef: 0.5
  policy_kwargs: dict(net_arch=dict(pi=[64, 64], vf=[64, 64]))
  env_wrapper:
  - titan_env.wrappers.with_training_options:
      decision_interval: 5
      features: true
      shaping_gamma: 0.99
      shaping_weight: 1.0
  env_kwargs:
    start: random
    wind: titan
    reward:
      touchdown_speed: 2.0
resolved:
  env_id: TitanParafoil-v0
  n_envs: 32
  n_timesteps: 4000000
  policy: MlpPolicy
  normalize:
    norm_obs: true
    norm_reward: true
    gamma: 0.99
  env_kwargs:
    start: random
    wind: titan
    reward:
      touchdown_speed: 2.0
    dispersions: titan
    truth: structural
  residual_scale: null
  training_options:
    decision_interval: 5
    features: true
    shaping_gamma: 0.99
    shaping_weight: 1.0
  vec_env: native
  train_seeds:
  - 4
  - 5
  - 6
  - 7
  - 8
  - 9
  - 10
  - 11
  - 12
  - 13
  - 14
  - 15
  - 16
  - 17
  - 18
  - 19
  - 20
  - 21
  - 22
  - 23
  - 24
  - 25
  - 26
  - 27
  - 28
  - 29
  - 30
  - 31
  - 32
  - 33
  - 34
  - 35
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
  run_dir: runs/ppo_both/ppo_s4_20261221-011432
  ppo:
    learning_rate: 0.0003
    n_steps: 256
    batch_size: 512
    n_epochs: 10
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: 0.2
    clip_range_vf: null
    normalize_advantage: true
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    target_kl: null
  n_envs: 32
  seed: 4
  vec_env: native
  env:
    start: random
