# Physics backend 'gpd'.
defaults:
  - base
  - _self_

backend: gpd
