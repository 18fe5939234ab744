# Double DQN on stable-baselines3 (Table I, learner rows).
name: ddqn
learning_rate: 1.0e-4        # DDQN learning rate
gamma: 0.99                  # gamma_d, discount factor
target_update_interval: 500  # target update frequency [steps]; counted in target_update_unit
target_update_unit: gradient_steps   # our reading of "500 steps" (docs/modeling/learn.md); uav_transitions: SB3's
uav_transitions_per_gradient_step: 20  # replay ratio, the same at every M: train_freq * M / 20 gradient steps per update
n_steps: 3                   # n-step returns: 3 control steps per bootstrap (0.15 s)
buffer_size: 200000
batch_size: 128
learning_starts: 2000
train_freq: 4
gradient_steps: 1
exploration_fraction: 0.3
exploration_initial_eps: 1.0
exploration_final_eps: 0.05
exploration_hold_max_s: 0.0  # > 0: temporally extended epsilon-greedy (Dabney et al. 2021), an exploration holds its random action k steps, P(k) ∝ k^-2, up to this long; off: it raised collisions (docs/modeling/learn.md)
exploration_hold_exponent: 2.0
net_arch: [256, 256]
q_head: factored             # Q = V + A_mot(primitive) + A_tele(node) (docs/modeling/learn.md); flat: one 35-way head
motion_features: [target_boundary, primitive_clearance]  # factored head: observation groups seen by V + A_mot only, not by A_tele (docs/modeling/learn.md)
tele_hysteresis: 0.2         # A3-like offset on the learned node advantage [Q units], chosen on validation seeds (docs/modeling/learn.md)
tele_hysteresis_scale: q      # q: the offset in Q units; alpha2: times alpha2 / default alpha2 per UAV (edge tier; docs/modeling/learn.md)
tele_time_to_trigger_s: 0.2  # deployed policy: execute a node request after 0.2 s unchanged, as the references' A3 (docs/modeling/learn.md)
max_grad_norm: 10.0
deploy_average_uav_steps: 250000  # the deployed greedy policy (evaluation, checkpoints) acts on the running average of the online weights over ~250k UAV transitions (learn/averaging.py); training acts on the online network
shield:                      # our extension, not the paper's: separation shield after the policy (docs/modeling/learn.md)
  enabled: false
  margin_factor: 2.0         # replace a primitive whose predicted closest approach is < 2 d_safe (as method=scripted)
  horizon_s: 2.0             # constant-velocity look-ahead [s]
  bounds_margin_m: 2.0       # keep 2 m inside the airspace after the look-ahead
  shielded_target: true      # bootstrap only from actions the shield allows in s' (false: plain argmax)
