"""auralservo: audio-based robot control from the ILD and the absolute sound energy.

A reference implementation of Magassouba, Bertin and Chaumette, "Audio-based robot
control from interchannel level difference and absolute sound energy" (IROS 2016).
"""

from .core.estimates import CircleEstimate, FixedEstimate, SourceEstimate
from .core.features import (
    EnergyFeature,
    EnergyInputError,
    Feature,
    ILDFeature,
    LogILDFeature,
    Measurement,
)
from .core.gains import AdaptiveGain, ConstantGain, paper_gain
from .core.geometry import MicPair, Pose, bearing, mic_midpoint, mic_positions, source_in_mic_frame
from .core.interaction import (
    exact_energy_interaction,
    exact_ild_interaction,
    ild_from_geometry,
    robot_jacobian,
)
from .core.law import Command, VelocityLimits
from .core.servo import (
    TASKS,
    GainNorm,
    InteractionAt,
    Servo,
    ServoConfig,
    ServoStatus,
    ServoStep,
    Task,
)
from .sensing.energies import (
    AudioInputError,
    EnergyReading,
    StreamingEnergyEstimator,
    frame_energies,
)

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
    "Feature",
    "GainNorm",
    "FixedEstimate",
    "ILDFeature",
    "InteractionAt",
    "LogILDFeature",
    "Measurement",
    "MicPair",
    "Pose",
    "Servo",
    "ServoConfig",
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
