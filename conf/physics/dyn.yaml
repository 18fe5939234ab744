# Physics backend 'dyn'.
defaults:
  - base
  - _self_

backend: dyn
