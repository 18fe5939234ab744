# @package _global_
# DDQN baseline: fixed alpha of Table I, no LLM, no HAPS directives.
defaults:
  - /learner: ddqn

method:
  name: ddqn
  edge_llm: false
  haps_llm: false
