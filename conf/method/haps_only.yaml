# @package _global_
# Ablation: DDQN + HAPS meta-controller only.
defaults:
  - /learner: ddqn

method:
  name: haps_only
  edge_llm: false
  haps_llm: true

# The DDQN family observes the target sphere's edge (docs/modeling/learn.md): at train=quick
# it lifts DDQN from 45 % to 88 % of scripted's reached rate. Envelope keeps it off: it loses
# its reaching with it.
env:
  observation:
    target_boundary: true
