# The cognitive tiers (Table I, "Algorithm & Cognitive Parameters").
t_llm_s: 1.0                 # T_LLM, UAV LLM reasoning interval [s]
t_haps_s: 5.0                # T_HAPS, HAPS strategic timescale [s]
t_edge_s: 0.6                # t_edge, edge inference latency [s]
t_cloud_s: 2.55              # t_cloud = t_inf + t_tx, cloud inference latency [s]
rho_thresh: -10.0            # rho_thresh, reflection trigger threshold
memory_k: 5                  # K, memory retrieval size [experiences]
memory_size: 200
trigger: threshold
latency_mode: modeled
on_late: wait
wr_stable_mbps: 20.0         # Stable link when WR >= 20 Mbps (Sec. IV-D)
warning_factor: 3.0          # Warning zone: d_safe <= d <= 3 d_safe (Sec. IV-D)
target_near_m: 50.0
target_far_m: 200.0
haps_near_quota_fraction: 0.8
# rule HAPS tier: near_quota is the paper's rule (Offload when n_c is close to Q_c: n_c >= f Q_c); options:
# breach (act only once a quota is exceeded) and offload (breach without Recall); docs/modeling/cognition.md
haps_rule: near_quota
write_transcript: true       # llm_transcript.jsonl in the run directory
transcript_segment_mb: 8.0   # the active transcript rotates into gzip segments (~70 B/call) at this size; 0: never
wait_margin_s: 5.0           # on_late=wait: wall time beyond the backend's timeout budget before giving up [s]
# Circuit breaker of the network (openai) tiers and the run's failure tolerance.
breaker_failures: 5          # consecutive failed calls that make a tier degraded (fallback, no calls)
breaker_wait_budget_s: 120.0 # ... or this much wall time waited on failing calls since the last success [s]
breaker_retry_ticks: 1       # degraded: tier ticks skipped before the first probe call
breaker_max_retry_ticks: 64  # the skip doubles after each failed probe, up to this many ticks
max_failure_fraction: 0.1    # a tier's failed/skipped share of decisions above this: exit code 4
