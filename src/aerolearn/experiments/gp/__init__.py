"""Thesis chapter 5: GP-NMPC against NMPC and NMHE-NMPC in the outdoor wind (5.22).

Experiments (run labels ``nmpc``, ``nmpc-nmhe``, ``gp-nmpc`` by default; any label flies them):

* ``gp/wind-wall`` — the M100 flies the chalk-wall survey path (:class:`WallSurvey`, 0.5 m/s,
  4.5 m from the wall) in the wind (5.22) with δ = [0.5, 0.5, 0], f_m = 3 N, T = 10 s, σ_ω = 0.3
  (Fig. 5.4). The yaw is the path's constant wall-facing heading: the two inclined distance
  sensors are not modelled. Optional extra runs: the thesis's §5.5.1 NMHE-NMPC input reference
  (``nmpc-nmhe_thesis-ur``) and GP-NMPC with the pseudo-periodic kernel (``gp-nmpc_pp``).
* ``gp/wind-sweep`` — f_m x T grid (Fig. 5.4f) on Ray, heat maps of the improvement.
* ``gp/quarry-switch`` — §5.5.2's protocol: the NMPC flies 42 s collecting data, then GP-NMPC
  takes over in the same wind (label ``gp-nmpc`` with ``gp_switch_time``), against NMPC.

All NMPC variants fly the same weights so that the labels differ only in what they learn:
(3.6)'s by default (on this simulator they track better than ch.5's for every label, so using
ch.5's would weaken NMPC and NMHE-NMPC too), ch.5's with ``learning.nmpc_weights = "thesis-5"``.
The NMHE's bounds scale with the vehicle's mass.

Modules: :mod:`~aerolearn.experiments.gp.wind_wall`, :mod:`~.quarry_switch`, :mod:`~.wind_sweep`;
the wind, the labels' GP settings and one set of flights in :mod:`~.wall`, figures and thesis rows
in :mod:`~.figures`.
"""
