# Offline, deterministic rule-based stand-in for both tiers (not an LLM): it reads the same
# prompt text and answers in the same format (docs/modeling/cognition.md lists the rules).
edge:
  backend: rule
  model: rule-edge
  rule_example_blend: 0.5    # weight of the mean of matching few-shot examples vs the rule table
haps:
  backend: rule
  model: rule-haps
