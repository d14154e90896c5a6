"""Named slices of aerolearn's state vectors (one definition instead of literal ``x[0:3]``).

The 12-state rigid body (:func:`aerolearn.models.rigid_body_ode`) is ``[x, y, z, u, v, w, phi,
theta, psi, p, q, r]``: position (m, world, z up), body velocity (m/s), ZYX Euler angles (rad) and
body rates (rad/s). The 6-state translational model (:func:`aerolearn.models.translational_ode`)
is ``[x, y, z, vx, vy, vz]``: position and world velocity, in the same places as the 12-state's
position and velocity. So ``x[POS]``, ``x[VEL]`` read either; ``x[ATT]``, ``x[RATES]`` need the
12-state. Slices work on numpy arrays (``X[:, POS]`` for a trajectory) and on CasADi symbols.
"""

from __future__ import annotations

#: number of states of the rigid-body model
N_STATE = 12
#: number of states of the translational model
N_TRANS = 6

#: position ``x, y, z`` (m, world) of either model
POS = slice(0, 3)
#: velocity: body ``u, v, w`` of the 12-state, world ``vx, vy, vz`` of the 6-state (m/s)
VEL = slice(3, 6)
#: ZYX Euler angles ``phi, theta, psi`` (rad) of the 12-state
ATT = slice(6, 9)
#: body rates ``p, q, r`` (rad/s) of the 12-state
RATES = slice(9, 12)
#: body velocity and attitude together (the 12-state's ``u .. psi``)
VEL_ATT = slice(3, 9)
#: the whole 12-state (e.g. at the front of a longer vector: an augmented state, an observation)
STATE = slice(0, N_STATE)
#: the whole 6-state
TRANS = slice(0, N_TRANS)

#: the four groups of the 12-state, by name, in order
GROUPS = {"position": POS, "velocity": VEL, "attitude": ATT, "rates": RATES}
