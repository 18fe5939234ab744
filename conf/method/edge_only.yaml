# @package _global_
# Ablation: DDQN + edge-LLM reflection only.
defaults:
  - /learner: ddqn

method:
  name: edge_only
  edge_llm: true
  haps_llm: false
