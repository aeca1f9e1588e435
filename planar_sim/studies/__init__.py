"""Studies run on the simulator: thin, reproducible experiments behind ``qprover analyze``.

* :mod:`planar_sim.studies.fig10`: the slip step response of the paper's Fig. 10 (one
  wheel from rest, s* = 0.8, K_p = K_i = 100), the nonlinear simulation against the
  linear prediction of :mod:`qprover.slip_loop`, and the data behind the short
  discontinuity at t = 0+.
* :mod:`planar_sim.studies.stability_map`: the closed loop of every controller stack on
  a bend, over a grid of cruise speed and minimum radius and several soils, run as
  independent tasks on dask.distributed, resumable, with heat maps and a Parquet table.
* :mod:`planar_sim.studies.plots`: their figures (data in, matplotlib ``Figure`` out).

The sub-modules are imported on demand (``import planar_sim.studies.fig10``), so that
importing this package imports neither dask nor matplotlib.
"""

__all__: list[str] = []
