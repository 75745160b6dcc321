"""auralservo: audio-based robot control from the ILD and the absolute sound energy.

A reference implementation of Magassouba, Bertin and Chaumette, "Audio-based robot
control from interchannel level difference and absolute sound energy" (IROS 2016).
"""

from .audio import AudioInputError, EnergyReading, StreamingEnergyEstimator, frame_energies
from .estimates import CircleEstimate, FixedEstimate, SourceEstimate
from .features import EnergyFeature, EnergyInputError, ILDFeature, Measurement
from .gains import AdaptiveGain, ConstantGain, paper_gain
from .geometry import MicPair, Pose, bearing, mic_midpoint, mic_positions, source_in_mic_frame
from .interaction import (
    exact_energy_interaction,
    exact_ild_interaction,
    ild_from_geometry,
    robot_jacobian,
)
from .law import Command, VelocityLimits
from .servo import TASKS, InteractionAt, Servo, ServoStatus, ServoStep, Task

__version__ = "0.1.0"

__all__ = [
    "AdaptiveGain",
    "AudioInputError",
    "CircleEstimate",
    "Command",
    "ConstantGain",
    "EnergyFeature",
    "EnergyInputError",
    "EnergyReading",
    "FixedEstimate",
    "ILDFeature",
    "InteractionAt",
    "Measurement",
    "MicPair",
    "Pose",
    "Servo",
    "ServoStatus",
    "ServoStep",
    "SourceEstimate",
    "StreamingEnergyEstimator",
    "TASKS",
    "Task",
    "VelocityLimits",
    "bearing",
    "exact_energy_interaction",
    "exact_ild_interaction",
    "frame_energies",
    "ild_from_geometry",
    "mic_midpoint",
    "mic_positions",
    "paper_gain",
    "robot_jacobian",
    "source_in_mic_frame",
]
