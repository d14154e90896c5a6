"""``faults/campaign``: randomized fault injection on every run label, survival and excursion.

Each fault type of :class:`~aerolearn.sim.faults.FaultKind` is flown ``runs`` times on every run
label through the same scenario (default: the shipped ``circle``, shortened to ``flight_time``);
run ``i`` of a fault type draws its onset, duration, magnitude or sign, direction and seed from
``derive_seed(seed, "fault", kind, "run", i)`` (:func:`draw_fault`), so every label meets the
identical fault and the numbers do not depend on the number of workers. The recipes are built for
the nominal vehicle and are not told of the fault (a payload lost in flight is not announced).

The Talon cascade of :mod:`aerolearn.experiments.nmhe.cascade_square` (``cascade``, ``cascade-nmhe``) flies the
model-mismatch faults (mass change, inertia mismatch, unmodelled drag; ``cascade_kinds``) on its
square with the thesis's K_F / K_tau drift and noise: its NMHE models the plant exactly and has no
process noise, so a mismatch shows what it does when the plant is not its model.

A run *survives* when its exit status is ``ok`` (:class:`~aerolearn.sim.outcome.ExitStatus`: no
crash, fly-away, non-finite state, and it tracked within the runner's ``diverged`` thresholds). A
run that raises is recorded as the status ``exception`` with its type and message, never raised.
For a reference jump the runner's peak and fly-away thresholds are raised by the jump and its mean
threshold by the jump times 2 s over the flight (a 5 m step is covered in about 2 s): the jump itself
is not a loss. Per fault type and label the report gives runs survived of ``runs``, the
maximum position excursion from the reference after ``settle_s`` (m; for a reference jump it
includes the jump),
command-bound violations and the mean fraction of the flight an estimate sat at a bound,
fallbacks per 1,000 controller steps (the controller's ``fallback``, the PID's ``held``; the
estimator's separately), non-finite commands of the controllers themselves (before any actuator
saturation) and exceptions.

Modules: :mod:`~aerolearn.experiments.faults.config` (the configuration),
:mod:`~.flights` (one faulted flight and its summary), :mod:`~.tables` (cells, table, figures,
notes), :mod:`~.campaign` (the experiment).
"""
