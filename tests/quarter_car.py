"""The quarter car the physics tests share (tire-model.md, section 8).

m = 400 kg on the hub, J = 1.2 kg*m^2 on the axle, r = 0.3 m (the default
radius), N = m*g on flat ground, the default traction tolerance.
"""

from tiremodel import GRAVITY, VehicleParameters

M, J, R = 400.0, 1.2, 0.3
N = M * GRAVITY  # 3922.66 N
V_TOL = 0.01  # v_traction_threshold default [m/s]
VEHICLE = VehicleParameters(mass=M, wheel_inertia=J)
TRACTION = "Tire is initially in traction"
