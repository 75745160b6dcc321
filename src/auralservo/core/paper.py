"""The paper's settings, in one place (Sec. VI-A and Fig. 6).

Every module that needs one of these imports it from here; nothing else repeats them.
"""

from __future__ import annotations

__all__ = [
    "SAMPLE_RATE",
    "FRAME_LENGTH",
    "FRAMES_PER_WINDOW",
    "WINDOW_LENGTH",
    "SPACING",
    "OFFSET",
    "DEPTH_ESTIMATE",
    "LATERAL_ESTIMATE",
    "GAIN_AT_ZERO",
    "GAIN_DECAY",
    "TEACH_DISTANCE",
]

#: The sound card's sampling rate, Hz (Sec. VI-A).
SAMPLE_RATE = 48000
#: Samples per frame delivered by the sound card (Sec. VI-A).
FRAME_LENGTH = 256
#: Frames whose energies make one window, about 53 ms (Sec. VI-A).
FRAMES_PER_WINDOW = 10
#: Samples in one energy window.
WINDOW_LENGTH = FRAME_LENGTH * FRAMES_PER_WINDOW
#: d, the microphone spacing in metres (Fig. 6).
SPACING = 0.31
#: D_x, the offset of the microphone midpoint from the wheel axis, in metres (Fig. 6).
OFFSET = 0.30
#: y-hat, the fixed depth estimate in metres (Fig. 6).
DEPTH_ESTIMATE = 1.0
#: |x-hat|, the fixed lateral estimate in metres: x-hat = sign(rho - 1) * 1 m (Fig. 6).
LATERAL_ESTIMATE = 1.0
#: lambda(x) = GAIN_AT_ZERO * exp(-GAIN_DECAY * x), x = ||e||_inf (Fig. 6).
GAIN_AT_ZERO = 0.45
GAIN_DECAY = 1.5
#: E* is learned with the robot this far in front of the loudspeaker, in metres (Sec. VI-B).
TEACH_DISTANCE = 0.8
