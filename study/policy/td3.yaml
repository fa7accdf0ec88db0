# Training configuration of the TD3 navigation policy (docs/policy.md), read by
# `xvr policy train`. Loaded by study.policy.config.load_training_config; see
# docs/policy.md for why each value is what it is.

seed: 1
total_timesteps: 500000      # environment steps, summed over all n_envs
n_envs: 4                    # DummyVecEnv: 4 worlds step together, one batched actor call
max_episode_steps: 300       # 30 s at 10 Hz; then the episode truncates (-1)
torch_threads: 1             # one core per training process

td3:
  net_arch: [256, 128, 64]   # actor and both critics
  learning_rate: 0.001
  buffer_size: 500000        # holds the whole run
  batch_size: 256
  gamma: 0.995               # far goals must outweigh standing still (0.99: 87% success, see docs)
  n_steps: 3                 # 3-step returns (SB3 NStepReplayBuffer): faster credit for sparse +-20
  tau: 0.005
  train_freq: 1              # every vectorised step (= n_envs environment steps) ...
  gradient_steps: 1          # ... one gradient step: 0.25 per environment step
  learning_starts: 5000
  policy_delay: 2
  target_policy_noise: 0.2
  target_noise_clip: 0.5
  action_noise:
    kind: normal             # SB3 NormalActionNoise, mean 0, per action component
    sigma: 0.1               # in network units ([-1, 1])

worlds:                      # study.nav.worlds.WorldDistribution of training worlds
  min_obstacles: 3
  max_obstacles: 7
  min_goal_distance: 1.5
  max_goal_distance: 7.0
  lateral_spread: 1.0
  facing_goal_fraction: 0.5

curriculum:                  # overrides of `worlds` from from_step on (SB3 callback)
  - {from_step: 0, min_goal_distance: 1.0, max_goal_distance: 4.0, min_obstacles: 0, max_obstacles: 2}
  - {from_step: 60000, min_goal_distance: 1.5, max_goal_distance: 7.0, min_obstacles: 1, max_obstacles: 5}
  - {from_step: 150000}        # the full `worlds` distribution above

evaluation:
  every_steps: 50000         # validate (deterministic actor) this often; the best is kept
  validation_episodes: 100
  validation_seed_start: 1000000
  test_episodes: 500
  test_seed_start: 2000000
  test_worlds:               # held-out test: 5 obstacles, WorldDistribution defaults otherwise
    min_obstacles: 5
    max_obstacles: 5
