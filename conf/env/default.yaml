# The H-MO-POMDP environment (Table I, "Algorithm & Cognitive Parameters", rewards).
observation:
  sensing_range_m: 50.0
  num_neighbours: 4
reward:
  energy_penalty: 0.1        # lambda, energy penalty coefficient
  distance_scale_m: 100.0    # d_scale; 1.0 is the paper-literal exp(-||x - x_target||)
  crash_penalty: -100.0      # rho_crash, collision crash penalty
  alpha: [1.0, 0.1, 0.2]     # alpha_{1,2,3}, UAV reward weights (projected onto the simplex by default)
  normalize_alpha: true
  wr_scale_mbps: 1.0
  haps_eta: [1.0, 50.0]      # eta_{1,2}, HAPS reward weights
zones: tbs_voronoi
