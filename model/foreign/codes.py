"""Numeric codes shared by the effect table (effects.py) and the right-hand sides.

An effect table is a float64 array, one row per dynamic effect:
``[code, location, p0, p1, p2, p3, p4, state_index]`` (state_index is -1 for effects
without a state of their own). Parameters per code are listed beside it.
"""

# locations
LOC_SWING = 0
LOC_PENDULUM = 1

# row layout
COL_CODE = 0
COL_LOC = 1
COL_P0 = 2
COL_STATE = 7
TABLE_WIDTH = 8

# codes and their parameters p0, p1, ...
DRAG = 1                 # c_q N m s^p/rad^p, exponent p
STRIBECK = 2             # d_mu N m, v_s rad/s, exponent p
BACKLASH = 3             # delta rad, k_contact N m/rad (0: ideal), c_contact N m s/rad
SPRING_STIFFNESS = 4     # k_3 N m/rad^3
COGGING = 5              # A N m, n per rev
DEFLECTION_DAMPING = 6   # c N m s/rad^3
LOCALISED_FRICTION = 7   # A N m, theta0 rad, w rad
LOAD_COULOMB = 8         # c (dimensionless)
DAMPING_DRIFT = 9        # db N m s/rad over the trial
HYSTERETIC = 10          # F_c N m, sigma N m/rad; one state: the friction torque N m
VELOCITY_LAG = 11        # tau_v s; one state: the lagged velocity rad/s

# width of the smooth onset of contact damping in the contact-backlash form, rad
CONTACT_RAMP_RAD = 1e-4
