# @package _global_
# DDQN baseline: fixed alpha of Table I, no LLM, no HAPS directives. The DDQN family (ddqn,
# edge_only, haps_only, hier_llm) shares conf/learner/ddqn.yaml and conf/env/default.yaml: the
# methods differ only in the tier switches below (tests/test_exp_configs.py checks it).
defaults:
  - /learner: ddqn

method:
  name: ddqn
  edge_llm: false
  haps_llm: false
