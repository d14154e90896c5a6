"""Safe automated NMPC tuning (thesis chapter 6): grading, active exploration, DNN robot model.

Submodules: :mod:`~aerolearn.tuning.grading` (Table 6.1, (6.5)–(6.8)),
:mod:`~aerolearn.tuning.nmpc` (the tuned NMPC of §6.3), :mod:`~aerolearn.tuning.episodes` (the
three flight modes),
:mod:`~aerolearn.tuning.exploration` (Algorithm 1, SQLite sessions, random and TPE baselines),
:mod:`~aerolearn.tuning.data` and :mod:`~aerolearn.tuning.model` (flight data, the five-lane DNN
of Fig. 6.1, the DNN plant; torch is imported only inside the model's functions),
:mod:`~aerolearn.tuning.tuner` (evaluators on the DNN or physics plant, sessions on Ray).
"""
