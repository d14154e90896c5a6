"""Thesis chapter 4: the simple-learning FLC (SL-FLC), on the second-order system and the tricopter.

* :mod:`~aerolearn.experiments.slflc.second_order` — ``slflc/second-order`` (§4.4, Fig. 4.1);
* the aerial cases of §4.5.3 (pieces they share in :mod:`~aerolearn.experiments.slflc.aerial`):

  * ``slflc/mass-variation`` — figure-8 with payload drops (case I, Fig. 4.5);
  * ``slflc/ground-effect`` — two-height circle 0.8 m <-> 0.125 m (case II, Fig. 4.7);
  * ``slflc/wind-hover`` — hover with sinusoidal z in the fans' wind (case III, Fig. 4.8);
  * ``slflc/mass-levels`` — one drop of four sizes x repeats (Fig. 4.6);
  * ``slflc/wind-levels`` — three fan speed levels x repeats (Fig. 4.9).

Run labels ``flc`` and ``sl-flc`` by default (any label is allowed, so SL-FLC and NMPC-NMHE can be
compared on the same seeded scenario). ``d_hat(0)`` of the aerial loops defaults to the simulated
vehicle's hover trim (:func:`~aerolearn.experiments.slflc.aerial.flc_trim_disturbance`), the
counterpart of the thesis's values that made the real FLC hover offset-free.
"""
