"""hetnet-uav: hierarchical LLM + deep-RL control of UAV swarms in an integrated
terrestrial / non-terrestrial network (ITNTN).

Layers (each importing only the ones above it):
config -> sim -> radio -> env -> cognition -> learn -> experiment -> analysis -> cli
"""

__version__ = "0.1.0"
