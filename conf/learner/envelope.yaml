# Envelope MORL (Yang et al., NeurIPS 2019); shares the DDQN rows of Table I.
defaults:
  - ddqn
  - _self_

name: envelope
n_steps: 3                   # n-step vector returns (MONStepReplayBuffer), as ddqn
uav_transitions_per_gradient_step: 20  # the ddqn replay ratio (40 with the flat head: 0.10 reached at quick)
motion_features: []          # the motion branch is DDQN's head; Envelope sees the same observation in its trunk
q_head: factored             # Q(s, w) = V + A_mot(p) + A_tele(c), each in R^K (flat: one (35 x K) head)
num_sample_weights: 4
homotopy_initial: 0.0         # lambda of (1 - lambda) L_A + lambda L_B; 0 throughout = the vector loss only (morl-baselines' default)
homotopy_final: 0.0           # 1.0 from mid-training left Q(s, w') unfitted off w' and made the envelope max pick it (docs/modeling/learn.md)
homotopy_fraction: 0.5
double_q: true               # online network picks (a', w'), target network evaluates
train_preferences: fixed     # act with alpha while training; updates still sample N_w preferences (sample: Yang et al.'s per-flight w)
vector_loss: huber           # L_A per objective: huber (as SB3's DQN) or mse (Yang et al.'s squared norm)
include_eval_weights: true   # alpha is one of the num_sample_weights preferences of every update
