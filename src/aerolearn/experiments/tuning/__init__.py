"""Chapter 6 experiments: the DNN robot model, the tuning benchmark, fine-tuning and evaluation.

* ``tuning/train-model``: physics-plant flights at 50 Hz -> dataset -> the five-lane DNN;
* ``tuning/calibrate``: random draws flown through the three modes at ``N_w = 0``; the pass rate
  ``p0(kappa)`` of Table 6.1 times a uniform factor and the ``kappa`` the benchmark then reads;
* ``tuning/benchmark``: Tables 6.2–6.5 (heuristic on/off, eps 0.5 vs 1, episode budgets, 10
  sessions each) plus Optuna TPE at equal budgets, every session on the DNN plant;
* ``tuning/fine-tune``: positive sets re-graded on the physics plant with battery sag, command
  delay and motor lag, then 30 episodes with eps = 0, lambda = 10 % there;
* ``tuning/evaluate``: the best ten sets on hover and sequential setpoints, DNN and physics plant.

Every flight flies in the world of the plant profile (:mod:`aerolearn.sim.profile`; ``--profile``):
``profile`` of ``tuning/train-model`` for the DNN's training flights, ``modes.profile``
(:class:`~aerolearn.tuning.episodes.FlightModesConfig`) for the graded episodes and for the
training flights of a model the experiment trains itself. On ``flight`` (the default) the physics
plant has the vehicle's mismatches, the controller sees the sensing setup's estimate, the DNN is
trained on that estimate and the physics-plant episodes are graded on it; on ``ideal`` everything
flies as before the profiles. ``metrics.json`` records the world as ``extra["plant"]``.

Sessions are stored in SQLite under the run's checkpoint directory as they go (``--resume`` picks
an interrupted run up) and copied beside the report at the end (``--resume`` of a finished run
starts from that copy, so a report can be rewritten without flying again); sessions run in
parallel on Ray (``--workers``, ``--address``).

Modules: one per experiment (:mod:`~aerolearn.experiments.tuning.train_model`, :mod:`~.calibrate`,
:mod:`~.benchmark`, :mod:`~.fine_tune`, :mod:`~.evaluate`) and :mod:`~.sessions` (the sessions'
store, the benchmark's settings and summary). The tuning machinery itself is
:mod:`aerolearn.tuning`.
"""
