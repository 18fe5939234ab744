# @package _global_
# The paper's proposal: DDQN + edge-LLM reflection + HAPS meta-controller.
defaults:
  - /learner: ddqn

method:
  name: hier_llm
  edge_llm: true
  haps_llm: true
