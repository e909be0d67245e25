r"""The stuck-signal check of a noisy sensor: n consecutive frames with one raw value.

A working sensor reads its quantity plus white noise of sigma and is quantised on the wire to the
LSB of its DBC signal (the signal's factor). Its raw value changes between frames: n consecutive
frames with one raw value, for i.i.d. Gaussian draws rounded to the LSB (sigma >> LSB), have the
probability

    P_n = sum_k p_k^n ~= LSB^(n-1) * integral(phi_sigma^n) = LSB^(n-1) (2 pi sigma^2)^(-(n-1)/2) / sqrt(n)

(p_k = LSB phi_sigma(x_k), the probability of one quantisation bin); a moving true value only makes
a repeat rarer. :func:`stuck_frames` takes the smallest n with P_n <= ``FALSE_RATE`` (1e-8 per frame).
Where the noise does not reach the LSB (sigma < 2 LSB) repeats are normal and the check is off
(None): a noise-free sensor (the rig's reference speed sensor, or any sensor with ``--no-noise``) is
never checked, so it can never trip. This is the classic stuck-signal monitor of a production ESC
sensor cluster (a frozen raw value over a debounce count).

**A noise that depends on the state.** The wheel-speed sensor's error is relative to the slip
(plant.sensors: lambda_meas = lambda (1 + s n), i.e. sigma_omega = s |omega r - V| / r): it vanishes
in free rolling, where a constant speed repeats its raw value normally. :class:`StuckSignal` then takes
each frame's sigma (a lower bound the caller derives from what it knows) and asks of a run of repeats
the frames its *least* noisy frame needs (P_n falls with sigma, so this bounds the false rate by
``FALSE_RATE`` per frame); a frame whose sigma is below 2 LSB is not counted, and does not end the run
either (the counted frames are independent draws all the same).
Pure: no bus, no clock. Used for the accelerometer (controller.accel_stuck, ``--estimation on``) and
for the wheel speeds and the reference vehicle speed (hil.nodes.plausibility).
"""
from __future__ import annotations

import math
from bisect import bisect_left

FALSE_RATE = 1e-8    # the stuck check's false detections per frame it accepts
MAX_FRAMES = 64      # the longest debounce the state-dependent check asks for (at sigma = 2 LSB: 12 frames)


def repeat_probability(frames: int, noise_sigma: float, lsb: float) -> float:
    """P_n: ``frames`` consecutive frames of a working sensor carrying one raw value (module doc)."""
    n = frames
    return lsb ** (n - 1) * (2.0 * math.pi * noise_sigma ** 2) ** (-(n - 1) / 2.0) / math.sqrt(n)


def stuck_frames(noise_sigma: float, lsb: float, false_rate: float = FALSE_RATE) -> int | None:
    """The smallest number of frames with one raw value that a working sensor shows with probability at most
    ``false_rate``; None where the noise does not reach the LSB (repeats are normal there)."""
    if not noise_sigma >= 2.0 * lsb or lsb <= 0.0:
        return None
    frames = 2
    while repeat_probability(frames, noise_sigma, lsb) > false_rate:
        frames += 1
    return frames


class StuckSignal:
    """Counts consecutive frames (each a new alive counter or receive time) carrying one raw value.

    ``frames``: the debounce count for a sensor of fixed noise (:func:`stuck_frames`; None: the check is off);
    or ``lsb`` with ``frames=None`` and a sigma passed with every sample (a state-dependent noise, module doc).
    ``latch``: ``stuck`` stays set once found (a diagnostic trouble code: the accelerometer); otherwise it is set
    while the run of repeats goes on and clears at the first frame with another value (the wheel and vehicle
    speeds, whose frames are refused while stuck and accepted again once the sensor moves)."""

    def __init__(self, frames: int | None, lsb: float = 0.0, latch: bool = True, false_rate: float = FALSE_RATE):
        self.frames = frames
        self.lsb = lsb
        self.latch = latch
        self.stuck = False
        self.stuck_at_s: float | None = None   # the first detection [s]
        self.detections = 0
        self._value: float | None = None
        self._repeats = 0
        self._sigma = math.inf    # the least sigma of the present run (state-dependent noise)
        # sigma at or above _sigma_for[n] needs at most n frames (P_n <= false_rate), n = 2..MAX_FRAMES
        self._sigma_for = (tuple(lsb / math.sqrt(2.0 * math.pi) * (false_rate * math.sqrt(n)) ** (-1.0 / (n - 1))
                                 for n in range(2, MAX_FRAMES + 1)) if frames is None and lsb > 0.0 else ())
        self._least_sigma = 2.0 * lsb   # below it a frame says nothing (_needed)
        # the bounds fall with n (checked here: so they do for a small false rate such as FALSE_RATE): then the first
        # one at or below sigma is found by bisecting their negatives (rising); otherwise (None) by a scan
        self._rising = tuple(-bound for bound in self._sigma_for) \
            if all(a >= b for a, b in zip(self._sigma_for, self._sigma_for[1:])) else None
        # the frames the present run needs, _needed(_sigma), kept with _sigma (at a run's start: for sigma = inf)
        self._needed_inf = self._needed(math.inf)
        self._run_needed = self._needed_inf

    def _needed(self, sigma: float) -> int | None:
        if not sigma >= self._least_sigma:
            return None
        if self._rising is not None:   # the first n whose bound sigma reaches: -sigma <= -bound
            index = bisect_left(self._rising, -sigma)
            return index + 2 if index < len(self._rising) else None
        for index, bound in enumerate(self._sigma_for):
            if sigma >= bound:
                return index + 2
        return None

    def sample(self, value: float, now_s: float, noise_sigma: float | None = None) -> bool:
        """One new frame's raw value (and, for a state-dependent noise, the frame's sigma); True while the signal
        is found stuck (with ``latch``: on the frame that finds it only)."""
        if self.stuck and self.latch:
            return False
        if value != self._value:
            self._value, self._repeats, self._sigma, self._run_needed = value, 0, math.inf, self._needed_inf
            self.stuck = False
        if self.frames is not None:
            needed = self.frames
        elif self._sigma_for:
            needed = None if noise_sigma is None else self._needed(noise_sigma)
            if needed is None:
                # a frame whose noise does not reach 2 LSB says nothing: it neither counts nor breaks the run (the
                # frames that do count are still independent draws with one raw value), and a value found stuck
                # stays stuck through it (a held wheel speed passing the car's speed)
                return self.stuck
            if noise_sigma < self._sigma:   # the run's least sigma, min(_sigma, noise_sigma), and what it needs
                self._sigma, self._run_needed = noise_sigma, needed
            needed = self._run_needed
        else:
            return False
        self._repeats += 1
        if self._repeats >= needed:
            if not self.stuck:
                self.detections += 1
                if self.stuck_at_s is None:
                    self.stuck_at_s = now_s
            self.stuck = True
            return True
        return False
