# Offline, deterministic rule-based stand-in for both tiers (not an LLM).
edge:
  backend: rule
  model: rule-edge
haps:
  backend: rule
  model: rule-haps
