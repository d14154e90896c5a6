"""The cascaded-PID baseline: ``pid/circle`` (:mod:`~aerolearn.experiments.pid.circle`), the
3D-printed tricopter on a 1.5 m circle without disturbance (not a thesis experiment: the baseline
the learning controllers are compared with).
"""
