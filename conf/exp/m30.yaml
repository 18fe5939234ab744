# @package _global_
# M = 30 UAVs (Table I sweeps M over {5, 10, 15, 20, 25, 30}). uav-hier train +exp=m30
scenario:
  num_uavs: 30
