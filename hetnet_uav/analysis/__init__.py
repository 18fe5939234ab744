"""Figures and tables from run directories: the paper's Fig. 3a-d, summaries, 3D renders.

- :func:`hetnet_uav.analysis.loading.load_runs` reads run / multirun directories.
- :func:`hetnet_uav.analysis.figures.make_figures` writes Fig. 3a-d and ``summary.{csv,md}``.
- :func:`hetnet_uav.analysis.render.render_run` draws an evaluation episode in 3D.
"""
