# Double DQN on stable-baselines3 (Table I, learner rows).
name: ddqn
learning_rate: 1.0e-4        # DDQN learning rate
gamma: 0.99                  # gamma_d, discount factor
target_update_interval: 500  # target update frequency [steps]; counted in UAV transitions (SB3: every 500 // M vector steps)
buffer_size: 200000
batch_size: 128
learning_starts: 2000
train_freq: 4
gradient_steps: 1
exploration_fraction: 0.3
exploration_initial_eps: 1.0
exploration_final_eps: 0.05
net_arch: [256, 256]
max_grad_norm: 10.0
