# @package _global_
# Envelope MORL baseline: vector Q-network, no LLM, no HAPS directives.
defaults:
  - /learner: envelope

method:
  name: envelope
  edge_llm: false
  haps_llm: false
