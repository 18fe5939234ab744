# The H-MO-POMDP environment (Table I, "Algorithm & Cognitive Parameters", rewards).
observation:
  sensing_range_m: 50.0      # neighbours farther than this are not observed
  num_neighbours: 4          # K nearest neighbours in o_t^m (padded and masked)
  velocity_scale_mps: 20.0   # feature scales (observation normalization)
  rate_scale_mbps: 50.0
  sinr_scale_db: 30.0
  rsrp_offset_dbm: -90.0
  rsrp_scale_db: 30.0
  rates_scale_rps: 10.0
  clip: 5.0
  target_near_scale_m: 20.0 # target_near features: relative target position / 20 m (clipped), the approach
  target_boundary: true     # + (distance - target radius) / 2 m, clipped to +-1: the target sphere's edge as a sign change (docs/modeling/learn.md); every learner's observation, DDQN's motion branch
  target_boundary_scale_m: 2.0
  node_rates: false         # + the A3 rate estimate per node (B/n' log2(1+SINR), HAPS capped); no gain measured (docs/modeling/learn.md)
  neighbour_approach: true  # + per neighbour: predicted miss distance / range, time of closest approach / T_h (env/approach.py)
  primitive_clearance: true # + per motion primitive: predicted closest approach to a neighbour / (3 d_safe); DDQN's motion branch
  clearance_factor: 3.0     # primitive_clearance saturates at 3 d_safe (the Warning zone's reach)
  approach_horizon_s: 2.0   # T_h: the sensing range over a head-on closing speed (50 m / 24 m/s)
  use_numba: true           # compiled observation kernel (numpy path: false)
reward:
  energy_penalty: 0.1        # lambda, energy penalty coefficient
  distance_scale_m: 100.0    # d_scale; 1.0 is the paper-literal exp(-||x - x_target||)
  crash_penalty: -100.0      # rho_crash, collision crash penalty
  proximity_penalty: -10.0   # safety objective: -10 x (1 - d_nn / (3 d_safe))+ per step in the Warning zone (our shaping)
  proximity_range_factor: 3.0  # Warning zone d_safe <= d <= 3 d_safe (Sec. IV-D); also the reach of approach_penalty
  proximity_horizon_s: 0.0     # > 0: the Warning-zone depth of the predicted closest approach instead of the distance now
  approach_penalty: -30.0      # safety objective, our shaping: -30 x danger of the chosen primitive's closest approach (docs/modeling/env.md)
  approach_horizon_s: 2.0      # danger = (1 - d*/(3 d_safe))+ (1 - t*/2 s), closing neighbours only
  approach_closing_only: true
  crash_causes: [separation, ground, out_of_bounds, obstacle, flipped]
  alpha: [1.0, 0.1, 0.2]     # alpha_{1,2,3}, UAV reward weights (projected onto the simplex by default)
  normalize_alpha: true
  wr_scale_mbps: 20.0        # WR / 20 Mbps, the paper's "Stable" threshold (docs/modeling/env.md)
  progress_weight: 1.0       # progress shaping w_p (d_prev - d) / progress_scale_m, potential-based
  progress_scale_m: 0.6      # cruise speed 12 m/s x T_fast 0.05 s: flying straight at the target earns ~w_p per step
  arrival_reward: 1.0        # R_tran bonus per step inside the target radius (stay at the target)
  haps_eta: [1.0, 50.0]      # eta_{1,2}, HAPS reward weights
haps:
  offload_load_fraction: 0.8 # Offload: congested TBS is relieved down to floor(0.8 * Q_c) users
  recall_load_fraction: 1.0  # Recall: zone TBS is refilled up to floor(1.0 * Q_c) users
zones: tbs_voronoi
zone_grid: [2, 2]
