"""Thesis chapter 3: adaptive NMPC-NMHE position control (run labels ``nmpc`` and ``nmpc-nmhe``).

Each experiment flies the same seeded scenario with every run label in ``controllers`` (any of
``pid``, ``flc``, ``sl-flc``, ``nmpc``, ``nmpc-nmhe``) and reports the thesis's Table 3.2 beside
our numbers. The simulator is not the thesis's lab: the targets are the thesis's direction and
most of its size.

Deviation (documented): the thesis's NMHE bounds (3.7) allow 1.35 <= m <= 2.0 kg, but its own
payload-drop case ends at 1.442 - 0.457 = 0.985 kg, and in ground effect the apparent mass
(m over the thrust ratio, 1.075 at 0.15 m with the multirotor model) falls below 1.35 kg too;
aerolearn's payload and ground-effect experiments use 0.8 <= m <= 2.0 kg.

Modules: :mod:`~aerolearn.experiments.nmhe.payload_drop`, :mod:`~.ground_effect`, :mod:`~.wind`
(wind circle and hover), :mod:`~.levels` (the level studies), :mod:`~.cascade_square` (the Talon
cascade of §3.4.2) and :mod:`~.tables` (Table 3.2 and the notes they share).
"""
