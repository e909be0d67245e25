r"""A stuck accelerometer, and what the speed filter integrates instead (``--estimation on``).

**The check** (:mod:`controller.stuck_signal`, shared with the wheel and vehicle speeds). A working
accelerometer reads the car's acceleration plus white noise of sigma
(``accel_noise_mps2``, 0.05 m/s^2) and is quantised on the wire to the LSB of ``IMU_Accel.LongAccel``
(0.001 m/s^2, the DBC's factor). Its raw value changes between frames: n consecutive frames with one
raw value, for i.i.d. Gaussian draws rounded to the LSB (sigma >> LSB), have the probability

    P_n = sum_k p_k^n ~= LSB^(n-1) * integral(phi_sigma^n) = LSB^(n-1) (2 pi sigma^2)^(-(n-1)/2) / sqrt(n)

(p_k = LSB phi_sigma(x_k), the probability of one quantisation bin); a moving true acceleration only
makes a repeat rarer. :func:`stuck_frames` takes the smallest n with P_n <= ``FALSE_RATE`` (1e-8 per
frame, ~4e-3 false detections an hour at the 100 Hz frame): with the packaged sigma and LSB, P_4 =
2.5e-7 and P_5 = 1.8e-9, so n = 5 frames (40 ms after the first repeat at 10 ms). Where the noise
does not reach the LSB (sigma < 2 LSB) repeats are normal and the check is off (None). This is the
classic stuck-signal monitor of a production ESC sensor cluster (a frozen raw value over a debounce
count).

**The substitute.** Once the accelerometer is found stuck (latched, as a diagnostic trouble code),
the speed filter integrates the acceleration the ECU's own commands give the car instead,
Eq. 12 with the tyre forces taken as the net axle torques over the wheel radii (Eq. 2 without
the wheels' inertia, tau_n = tau_m g - tau_b: the torque the ECU asked of each axle):

    V' ~= (tau_n,f / r_f + tau_n,r / r_r - F_aero(V)) / M

Its error (rolling resistance, the wheels' inertia, an unknown axle disturbance) is a slowly moving
offset, which the filter's offset state b learns from the rear-axle releases as it learned the
accelerometer's (the offset is re-started at its prior: what was learned belonged to the sensor).
Pure: no bus, no clock.
"""
from __future__ import annotations

from controller.stuck_signal import FALSE_RATE, StuckSignal, repeat_probability, stuck_frames  # noqa: F401
from plant.params import VehicleParams


def commanded_acceleration_mps2(net_front_nm: float, net_rear_nm: float, speed_mps: float,
                                model: VehicleParams) -> float:
    """V' from the net axle torques the ECU commanded (module doc; Eq. 2, 12) [m/s^2]."""
    body = model.body
    force_n = (net_front_nm / model.front_wheel.loaded_radius_m + net_rear_nm / model.rear_wheel.loaded_radius_m
               - body.drag_force_n(speed_mps))
    return force_n / body.mass_kg
