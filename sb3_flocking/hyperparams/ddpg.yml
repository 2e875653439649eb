# rl-zoo3 hyperparameters of the paper's DDPG set-up (Bezcioglu et al. 2021, IV-D), the same
# as sb3_flocking.paper_ddpg and `sb3-flocking train`. Written from sb3_flocking/settings.py by
# `python -m sb3_flocking.hyperparams`: change a value there, not here. Train and replay with
# (docs/sweeps.md):
#
#   python -m rl_zoo3.train --algo ddpg --env AESFlock-v0 --gym-packages sb3_flocking \
#       -conf "$(python -m sb3_flocking.zoo)"     # this file; or: -conf sb3_flocking.hyperparams
#   python -m rl_zoo3.enjoy --algo ddpg --env AESFlock-v0 --gym-packages sb3_flocking \
#       -f logs/ --no-render -n 1000
#
# policy: FlockPolicy (paper CNN, paper init, SGD with momentum), loaded by its dotted path;
#   the v1 ids add the flocking recipe's policy_kwargs (Adam, the actor's own rate, ...).
# env_wrapper: sb3_flocking.zoo.action_mean_reward adds eq. 6's w_a * mean(a_norm) term *inside*
#   rl-zoo3's Monitor (a plain ActionMeanReward there would sit outside it, and the logged
#   returns would miss the term the agent trains on).
# env_kwargs: reward_weights = (w_F, w_psi) of eq. 6 (paper: w_F in [10, 20], w_psi = 1).
# noise: OU with rl-zoo3's and SB3's theta and dt (as paper_ddpg); noise_std in SB3's
#   normalised action space [-1, 1]. The v1 ids' recipe explores with noise="swarm", which
#   rl-zoo3 cannot name: the callback sb3_flocking.zoo.ExplorationNoise builds it at the start
#   of training as paper_ddpg does (one draw per swarm and decision). The v1 ids imitate
#   the package's law of their mode (the individual ids the local feedback law, with the fold
#   repair; the collective ids the best constant gains): the callback sb3_flocking.zoo.Imitate
#   clones the actor and attaches them at the start of training.

AESFlock-v0:
  n_timesteps: 100000.0
  policy: "sb3_flocking.policies.FlockPolicy"
  learning_rate: 0.0001
  batch_size: 32
  buffer_size: 100000
  learning_starts: 1000
  tau: 0.005
  gamma: 0.99
  env_wrapper: [{"sb3_flocking.zoo.action_mean_reward": {"weight": 1.0}}]
  env_kwargs: {"reward_weights": [10.0, 1.0]}
  monitor_kwargs: "dict(info_keywords=('global_force', 'alignment', 'polarisation', 'mean_strain', 'time_to_flock', 'flocked', 'action_reward'))"
  callback: ["sb3_flocking.zoo.FlockSpecCallback"]
  noise_type: "ornstein-uhlenbeck"
  noise_std: 0.2

AESFlockIndividual-v0:
  n_timesteps: 100000.0
  policy: "sb3_flocking.policies.FlockPolicy"
  learning_rate: 0.0001
  batch_size: 32
  buffer_size: 100000
  learning_starts: 1000
  tau: 0.005
  gamma: 0.99
  env_wrapper: [{"sb3_flocking.zoo.action_mean_reward": {"weight": 1.0}}]
  env_kwargs: {"reward_weights": [10.0, 1.0]}
  monitor_kwargs: "dict(info_keywords=('global_force', 'alignment', 'polarisation', 'mean_strain', 'time_to_flock', 'flocked', 'action_reward'))"
  callback: ["sb3_flocking.zoo.FlockSpecCallback"]
  noise_type: "ornstein-uhlenbeck"
  noise_std: 0.2

AESFlock100-v0:
  n_timesteps: 100000.0
  policy: "sb3_flocking.policies.FlockPolicy"
  learning_rate: 0.0001
  batch_size: 32
  buffer_size: 100000
  learning_starts: 1000
  tau: 0.005
  gamma: 0.99
  env_wrapper: [{"sb3_flocking.zoo.action_mean_reward": {"weight": 1.0}}]
  env_kwargs: {"reward_weights": [10.0, 1.0]}
  monitor_kwargs: "dict(info_keywords=('global_force', 'alignment', 'polarisation', 'mean_strain', 'time_to_flock', 'flocked', 'action_reward'))"
  callback: ["sb3_flocking.zoo.FlockSpecCallback"]
  noise_type: "ornstein-uhlenbeck"
  noise_std: 0.2

AESFlock100Individual-v0:
  n_timesteps: 100000.0
  policy: "sb3_flocking.policies.FlockPolicy"
  learning_rate: 0.0001
  batch_size: 32
  buffer_size: 100000
  learning_starts: 1000
  tau: 0.005
  gamma: 0.99
  env_wrapper: [{"sb3_flocking.zoo.action_mean_reward": {"weight": 1.0}}]
  env_kwargs: {"reward_weights": [10.0, 1.0]}
  monitor_kwargs: "dict(info_keywords=('global_force', 'alignment', 'polarisation', 'mean_strain', 'time_to_flock', 'flocked', 'action_reward'))"
  callback: ["sb3_flocking.zoo.FlockSpecCallback"]
  noise_type: "ornstein-uhlenbeck"
  noise_std: 0.2

AESFlock-v1:
  n_timesteps: 60000.0
  policy: "sb3_flocking.policies.FlockPolicy"
  learning_rate: 0.001
  batch_size: 32
  buffer_size: 100000
  learning_starts: 1000
  tau: 0.005
  gamma: 0.99
  env_wrapper: [{"sb3_flocking.zoo.action_mean_reward": {"weight": 0.0}}]
  env_kwargs: {"reward_weights": [10.0, 1.0]}
  monitor_kwargs: "dict(info_keywords=('global_force', 'alignment', 'polarisation', 'mean_strain', 'time_to_flock', 'flocked', 'action_reward', 'flocked_shape', 'time_to_flock_shape'))"
  callback: ["sb3_flocking.zoo.FlockSpecCallback", {"sb3_flocking.zoo.ExplorationNoise": {"noise": "swarm", "sigma": 0.3, "robot_sigma": 0.0}}, {"sb3_flocking.zoo.Imitate": {"weight": 10.0, "clone_epochs": 40, "clone_swarms": 300, "fold_repair": false}}]
  n_envs: 4
  policy_kwargs: "dict(optimizer_class=th.optim.Adam, max_grad_norm=10.0, actor_learning_rate=0.0001, actor_saturation_penalty=1.0)"

AESFlockIndividual-v1:
  n_timesteps: 60000.0
  policy: "sb3_flocking.policies.FlockPolicy"
  learning_rate: 0.001
  batch_size: 32
  buffer_size: 100000
  learning_starts: 1000
  tau: 0.005
  gamma: 0.99
  env_wrapper: [{"sb3_flocking.zoo.action_mean_reward": {"weight": 0.0}}]
  env_kwargs: {"reward_weights": [10.0, 1.0]}
  monitor_kwargs: "dict(info_keywords=('global_force', 'alignment', 'polarisation', 'mean_strain', 'time_to_flock', 'flocked', 'action_reward', 'flocked_shape', 'time_to_flock_shape'))"
  callback: ["sb3_flocking.zoo.FlockSpecCallback", {"sb3_flocking.zoo.ExplorationNoise": {"noise": "swarm", "sigma": 0.3, "robot_sigma": 0.1}}, {"sb3_flocking.zoo.Imitate": {"weight": 10.0, "clone_epochs": 40, "clone_swarms": 300, "fold_repair": true}}]
  n_envs: 4
  policy_kwargs: "dict(optimizer_class=th.optim.Adam, max_grad_norm=10.0, actor_learning_rate=0.0001, actor_saturation_penalty=1.0, robot_head=64)"

AESFlock100-v1:
  n_timesteps: 60000.0
  policy: "sb3_flocking.policies.FlockPolicy"
  learning_rate: 0.001
  batch_size: 32
  buffer_size: 100000
  learning_starts: 1000
  tau: 0.005
  gamma: 0.99
  env_wrapper: [{"sb3_flocking.zoo.action_mean_reward": {"weight": 0.0}}]
  env_kwargs: {"reward_weights": [10.0, 1.0]}
  monitor_kwargs: "dict(info_keywords=('global_force', 'alignment', 'polarisation', 'mean_strain', 'time_to_flock', 'flocked', 'action_reward', 'flocked_shape', 'time_to_flock_shape'))"
  callback: ["sb3_flocking.zoo.FlockSpecCallback", {"sb3_flocking.zoo.ExplorationNoise": {"noise": "swarm", "sigma": 0.3, "robot_sigma": 0.0}}, {"sb3_flocking.zoo.Imitate": {"weight": 10.0, "clone_epochs": 40, "clone_swarms": 300, "fold_repair": false}}]
  n_envs: 4
  policy_kwargs: "dict(optimizer_class=th.optim.Adam, max_grad_norm=10.0, actor_learning_rate=0.0001, actor_saturation_penalty=1.0)"

AESFlock100Individual-v1:
  n_timesteps: 60000.0
  policy: "sb3_flocking.policies.FlockPolicy"
  learning_rate: 0.001
  batch_size: 32
  buffer_size: 100000
  learning_starts: 1000
  tau: 0.005
  gamma: 0.99
  env_wrapper: [{"sb3_flocking.zoo.action_mean_reward": {"weight": 0.0}}]
  env_kwargs: {"reward_weights": [10.0, 1.0]}
  monitor_kwargs: "dict(info_keywords=('global_force', 'alignment', 'polarisation', 'mean_strain', 'time_to_flock', 'flocked', 'action_reward', 'flocked_shape', 'time_to_flock_shape'))"
  callback: ["sb3_flocking.zoo.FlockSpecCallback", {"sb3_flocking.zoo.ExplorationNoise": {"noise": "swarm", "sigma": 0.3, "robot_sigma": 0.1}}, {"sb3_flocking.zoo.Imitate": {"weight": 10.0, "clone_epochs": 40, "clone_swarms": 300, "fold_repair": true}}]
  n_envs: 4
  policy_kwargs: "dict(optimizer_class=th.optim.Adam, max_grad_norm=10.0, actor_learning_rate=0.0001, actor_saturation_penalty=1.0, robot_head=64)"
