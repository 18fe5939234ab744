# @package _global_
# DDQN baseline: fixed alpha of Table I, no LLM, no HAPS directives.
defaults:
  - /learner: ddqn

method:
  name: ddqn
  edge_llm: false
  haps_llm: false

# The DDQN family observes the target sphere's edge (docs/modeling/learn.md): at train=quick
# it lifts DDQN from 45 % to 88 % of scripted's reached rate. Envelope keeps it off: it loses
# its reaching with it.
env:
  observation:
    target_boundary: true
