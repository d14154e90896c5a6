"""Controllers, each with the same ``step(t, measurement, reference, estimate)`` interface.

* :mod:`~aerolearn.control.pid` — the cascaded PID baseline (position P, then velocity PI);
* :mod:`~aerolearn.control.nmpc` — the position NMPC of the point-mass model (thesis (3.1), (3.6)),
  with run-time weights, thrust and tilt bounds, a solve-time budget and a fallback command;
* :mod:`~aerolearn.control.cascade` — the cascade of thesis §3.4.2.2: a high-level position NMPC,
  the allocation to rotor speeds and tilt, and a low-level attitude NMPC (the Talon tricopter);
* :mod:`~aerolearn.control.flc` — feedback linearization with simple learning (FLC, FLC-I, SL-FLC,
  thesis ch. 4) of a second-order system; :mod:`~aerolearn.control.flc_aerial` — three such
  loops as the position controller of an aerial robot;
* :mod:`~aerolearn.control.gp_nmpc` — the NMPC with an online Gaussian-process disturbance model
  (thesis ch. 5).

Commands are ``[phi, theta, psi, F_z]`` (rad, rad, rad, N) for the high-level controllers. Run
labels (:mod:`aerolearn.recipes`) build them with their estimators.
"""
