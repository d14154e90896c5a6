"""Moving-horizon estimators of what the model gets wrong.

* :mod:`~aerolearn.estimation.nmhe` — the NMHE of the point-mass model (thesis ch. 3): a window of
  the last ``M`` measured velocities, attitudes and thrusts, solved as an OCP with a free initial
  state, estimates the mass and the external force (kg, N) within bounds, with an arrival cost.
* :mod:`~aerolearn.estimation.cascade_nmhe` — the cascade's 12-state NMHE of the rigid body
  (thesis §3.4.2.2): it estimates the states and the rotor coefficients ``K_F``, ``K_tau``.
* :mod:`~aerolearn.estimation.gating` — one :class:`~aerolearn.estimation.gating.InnovationGate`
  for both: an innovation test that replaces outliers by the model's prediction, a stale-sample age
  limit and a reset path; an estimate is trusted only after the window has settled.
* :mod:`~aerolearn.estimation.window` — the lifecycle both NMHEs specialise
  (:class:`~aerolearn.estimation.window.MovingHorizonEstimator`: window, arrival cost, skipped
  samples, gating, resets) and what every estimator does with a solved window.

Every estimator reports its estimate with its bounds, so that reports can say how long it sat at
one (see :mod:`aerolearn.experiments.metrics`).
"""
