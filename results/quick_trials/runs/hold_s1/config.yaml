scenario:
  num_uavs: 20
  num_tbs: 4
  airspace_size_m:
  - 1000.0
  - 1000.0
  - 300.0
  d_safe_m: 5.0
  mission_layout: corridor
  min_altitude_m: 100.0
  max_altitude_m: 140.0
  min_mission_distance_m: 150.0
  max_mission_distance_m: 400.0
  corridor_width_m: 40.0
  edge_margin_m: 20.0
  target_radius_m: 10.0
  t_max_s: 60.0
  obstacles: []
physics:
  backend: dyn
  urdf: hetnet_quad.urdf
  dt_s: 0.05
  substeps: 10
  gravity_mps2: 9.81
  mass_kg: 1.5
  ground_effect: true
  drag: true
  use_numba: true
  flip_tilt_rad: 1.5708
  controller:
    mode: velocity
    cruise_speed_mps: 12.0
    climb_speed_mps: 4.0
    primitives:
    - hover
    - +x
    - -x
    - +y
    - -y
    - +z
    - -z
    rpm_pattern_delta: 0.2
    max_tilt_rad: 0.6
    vel_kp:
    - 1.8
    - 1.8
    - 3.0
    vel_ki:
    - 0.1
    - 0.1
    - 0.5
    att_kp:
    - 40.0
    - 40.0
    - 8.0
    att_kd:
    - 8.0
    - 8.0
    - 2.0
radio:
  tbs:
    layout: grid
    ring_radius_fraction: 0.6
    mast_height_m: 25.0
    carrier_hz: 2100000000.0
    bandwidth_hz: 20000000.0
    tx_power_dbm: 40.0
    peak_gain_dbi: 8.0
    downtilt_deg: 6.0
    vertical_beamwidth_deg: 10.0
    side_lobe_level_db: 30.0
    quota: 5
  haps:
    altitude_m: 20000.0
    carrier_hz: 2000000000.0
    bandwidth_hz: 20000000.0
    tx_power_dbm: 40.0
    antenna_gain_dbi: 30.0
    capacity_bps: 100000000.0
    quota: 5
  channel:
    eta_los: 2.0
    eta_nlos: 3.5
    los_model: al_hourani
    los_a: 9.61
    los_b: 0.16
    los_decorrelation_m: 50.0
    rician_k_db: 15.0
    fading: true
    fading_correlation: 0.9
    noise_psd_dbm_hz: -174.0
  cross_tier_interference: false
  interference_from: loaded
  bandwidth_sharing: equal
  admission: soft
  initial_attach: rsrp_with_room
  handover_penalty_mbps: 5.0
  handover_interruption_s: 0.05
  out_of_airspace: raise
  use_numba: true
env:
  observation:
    sensing_range_m: 50.0
    num_neighbours: 4
    own_state: true
    attitude: false
    target: true
    neighbours: true
    link: true
    node_measurements: true
    node_loads: true
    weights: true
    haps_directive: true
    target_near: true
    target_near_scale_m: 20.0
    target_boundary: true
    target_boundary_scale_m: 2.0
    node_rates: false
    neighbour_approach: true
    approach_horizon_s: 2.0
    primitive_clearance: true
    clearance_factor: 3.0
    velocity_scale_mps: 20.0
    rate_scale_mbps: 50.0
    sinr_scale_db: 30.0
    rsrp_offset_dbm: -90.0
    rsrp_scale_db: 30.0
    rates_scale_rps: 10.0
    clip: 5.0
    use_numba: true
  reward:
    energy_penalty: 0.1
    distance_scale_m: 100.0
    crash_penalty: -100.0
    crash_causes:
    - separation
    - ground
    - out_of_bounds
    - obstacle
    - flipped
    alpha:
    - 1.0
    - 0.1
    - 0.2
    normalize_alpha: true
    wr_scale_mbps: 20.0
    progress_weight: 1.0
    progress_scale_m: 0.6
    arrival_reward: 1.0
    proximity_penalty: -10.0
    proximity_range_factor: 3.0
    proximity_horizon_s: 0.0
    approach_penalty: -30.0
    approach_horizon_s: 2.0
    approach_closing_only: true
    haps_eta:
    - 1.0
    - 50.0
  haps:
    offload_load_fraction: 0.8
    recall_load_fraction: 1.0
  zones: tbs_voronoi
  zone_grid:
  - 2
  - 2
method:
  name: ddqn
  edge_llm: false
  haps_llm: false
  reference: false
  handover_hysteresis_mbps: 5.0
  time_to_trigger_s: 0.2
  avoid_neighbours: true
  lookahead_s: 0.5
  avoid_range_factor: 8.0
  avoid_margin_factor: 2.0
  avoid_horizon_s: 2.0
learner:
  name: ddqn
  learning_rate: 0.0001
  gamma: 0.99
  target_update_interval: 500
  target_update_unit: gradient_steps
  uav_transitions_per_gradient_step: 20
  n_steps: 3
  q_head: factored
  motion_features:
  - target_boundary
  - primitive_clearance
  tele_hysteresis: 0.2
  tele_hysteresis_scale: q
  tele_time_to_trigger_s: 0.2
  shield:
    enabled: false
    margin_factor: 2.0
    horizon_s: 2.0
    bounds_margin_m: 2.0
    shielded_target: true
  buffer_size: 200000
  batch_size: 128
  learning_starts: 2000
  train_freq: 4
  gradient_steps: 1
  exploration_fraction: 0.3
  exploration_initial_eps: 1.0
  exploration_final_eps: 0.05
  exploration_hold_max_s: 5.0
  exploration_hold_exponent: 2.0
  net_arch:
  - 256
  - 256
  max_grad_norm: 10.0
  deploy_average_uav_steps: 250000.0
  num_sample_weights: 1
  homotopy_initial: 0.0
  homotopy_final: 1.0
  homotopy_fraction: 0.5
  double_q: true
  vector_loss: huber
  include_eval_weights: true
  train_preferences: sample
cognition:
  t_llm_s: 1.0
  t_haps_s: 5.0
  t_edge_s: 0.6
  t_cloud_s: 2.55
  rho_thresh: -10.0
  memory_k: 5
  memory_size: 200
  trigger: threshold
  latency_mode: modeled
  on_late: wait
  wr_stable_mbps: 20.0
  warning_factor: 3.0
  target_near_m: 50.0
  target_far_m: 200.0
  haps_near_quota_fraction: 0.8
  haps_rule: near_quota
  write_transcript: true
  transcript_segment_mb: 8.0
  wait_margin_s: 5.0
  breaker_failures: 5
  breaker_wait_budget_s: 120.0
  breaker_retry_ticks: 1
  breaker_max_retry_ticks: 64
  max_failure_fraction: 0.1
llm:
  edge:
    backend: rule
    model: rule-edge
    base_url: http://127.0.0.1:8000/v1
    api_key_env: OPENAI_API_KEY
    temperature: 0.0
    max_tokens: 64
    timeout_s: 30.0
    max_answer_bytes: 65536
    max_retries: 2
    retry_backoff_s: 0.5
    max_concurrency: 32
    structured_output: false
    system_prompt: null
    extra_body: {}
    transcript: null
    on_missing: error
    rule_example_blend: 0.5
  haps:
    backend: rule
    model: rule-haps
    base_url: http://127.0.0.1:8000/v1
    api_key_env: OPENAI_API_KEY
    temperature: 0.0
    max_tokens: 64
    timeout_s: 30.0
    max_answer_bytes: 65536
    max_retries: 2
    retry_backoff_s: 0.5
    max_concurrency: 32
    structured_output: false
    system_prompt: null
    extra_body: {}
    transcript: null
    on_missing: error
    rule_example_blend: 0.5
train:
  profile: quick
  total_uav_steps: 1000000
  checkpoint_every_uav_steps: 250000
  eval_seeds:
  - 1000
  - 1001
  - 1002
  eval_duration_s: 60.0
  eval_motion_epsilon: 0.0
  steps_csv_every_s: 1.0
  progress: log
  tensorboard: true
  device: cpu
  torch_threads: 1
  log_every_s: 10.0
  save_replay_buffer: false
  eval_trajectory: true
seed: 1
resume: false
overwrite: false
run_dir: null
