# @package _global_
# DDQN baseline: fixed alpha of Table I, no LLM, no HAPS directives.
defaults:
  - /learner: ddqn

method:
  name: ddqn
  edge_llm: false
  haps_llm: false

# The target sphere's edge as one feature, for flying only: V and A_mot see it, A_tele (the node
# choice) does not (docs/modeling/learn.md). train=quick, 3 seeds: reached 0.96 against 0.45
# without it (scripted 0.98). train=paper, 3 seeds: 0.96 reached, 32.9 Mbps, HO 0.0042, against
# 0.967 / 29.8 / 0.0060 without it and 0.935 / 25.9 with the feature in the shared trunk (2 seeds).
# hier_llm, edge_only and haps_only do not have it: not measured with it at train=paper.
env:
  observation:
    target_boundary: true
learner:
  motion_features: [target_boundary]
