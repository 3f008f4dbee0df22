"""The FMI variable names the master moves between the Vehicle and Bridge FMUs, defined once.

Both the co-simulation (:mod:`orchestrator.engines.cosim`), the check of users' vehicle FMUs
(:mod:`orchestrator.fmi.vehicle_fmus`) and the SSP export (:mod:`orchestrator.fmi.ssp`) build
their variable lists from these tuples.
"""

from __future__ import annotations

__all__ = ["MOTION_SUFFIXES", "BODY_OUTPUTS", "VEHICLE_OUTPUTS"]

#: Rows of a motion block: displacements, rates, accelerations of (y, θ, z).
MOTION_SUFFIXES = ("y", "roll", "z", "vy", "vroll", "vz", "ay", "aroll", "az")
#: Outputs of each rigid body of a car (body, bogies): motions, then accelerations.
BODY_OUTPUTS = ("y", "roll", "yaw", "z", "pitch", "ay", "aroll", "ayaw", "az", "apitch")
#: Vehicle outputs read every step, in buffer order (the first 12 are the loads for the bridge).
VEHICLE_OUTPUTS = (
    [f"wheelset[{k}].{f}" for f in ("Fy_s", "Mx_s", "Fz_s") for k in range(1, 5)]
    + [f"wheelset[{k}].x" for k in range(1, 5)]
    + [f"wheelset[{k}].{f}" for f in ("Fz", "Fy", "Mx") for k in range(1, 5)]
    + [f"{b}.{m}" for b in ("body", "bogie[1]", "bogie[2]") for m in BODY_OUTPUTS]
)
