# @package _global_
# Ablation: DDQN + HAPS meta-controller only.
defaults:
  - /learner: ddqn

method:
  name: haps_only
  edge_llm: false
  haps_llm: true
