# @package _global_
# M = 5 UAVs (Table I sweeps M over {5, 10, 15, 20, 25, 30}). uav-hier train +exp=m5
scenario:
  num_uavs: 5
