"""The paper's law q_dot = -lambda J-hat^-1 e (eqs. 6, 40-41) over N robots in one call."""

from __future__ import annotations

import numba
import numpy as np

from ..core.estimates import FixedEstimate
from ..core.features import EnergyFeature, ILDFeature, LogILDFeature
from ..core.gains import AdaptiveGain, ConstantGain
from ..core.servo import GainNorm, InteractionAt, Servo
from . import _law_kernel as lk

__all__ = ["BatchedServo", "PAPERS_LAW"]

#: Scenario overrides that switch off what the scalar servo adds to the paper's law and
#: :class:`BatchedServo` refuses (``scenario.with_overrides(**PAPERS_LAW)``): the activity
#: detector (with its noise subtraction and known first silence), the feed-forward and
#: the front-back probe.
PAPERS_LAW = {"servo.activity.enabled": False, "servo.activity.subtract": False,
              "servo.activity.start_silent": False, "servo.feedforward.enabled": False,
              "servo.frontback.enabled": False}  # fmt: skip

#: (feature kinds, inputs) of the tasks the batched law runs
_TASKS = {
    (("rho", "energy"), ("u", "omega")): lk.ILD_ENERGY,
    (("rho",), ("omega",)): lk.ILD_ONLY,
}


class BatchedServo:
    """The law of a :class:`~auralservo.core.servo.Servo`, for N robots at once.

    It supports what the paper runs: the tasks ``"ild+energy"`` (eq. 40) and ``"ild"``
    (rotation only, Fig. 3), the ratio or log ILD, the fixed estimate (Fig. 6), the adaptive
    or a constant gain reading ||e||_inf, L-hat at the current features and the scaling
    saturation. Anything else (an activity detector, the feed-forward, the front-back
    probe among them) raises ValueError. Each robot has its own desired features (rho*,
    E*); one robot gets exactly the scalar servo's command (tested).
    """

    def __init__(self, servo: Servo) -> None:
        if not isinstance(servo, Servo):
            raise TypeError(f"servo must be a Servo, got {servo!r}")
        config = servo.config
        task = config.task
        kinds = (ILDFeature, LogILDFeature, EnergyFeature)
        shape = (tuple(f.key for f in task.features), task.dofs)
        if shape not in _TASKS or not all(isinstance(f, kinds) for f in task.features):
            raise ValueError(
                "the batched law runs the tasks 'ild+energy' and 'ild' (the paper's features), "
                f"got {task.name or task!r}"
            )
        log_ild = isinstance(task.features[0], LogILDFeature)
        if not isinstance(config.estimate, FixedEstimate):
            raise ValueError(f"the batched law needs the fixed estimate, got {config.estimate!r}")
        if config.interaction is not InteractionAt.CURRENT:
            raise ValueError("the batched law evaluates L-hat at the current features only")
        # what the scalar servo adds to the paper's law: refused, not silently left out
        for name, on, key in (
            ("activity detector", config.activity is not None, "servo.activity.enabled"),
            ("feed-forward", config.feedforward is not None, "servo.feedforward.enabled"),
            ("front-back probe", config.frontback is not None, "servo.frontback.enabled"),
        ):  # fmt: skip
            if on:
                raise ValueError(f"the batched law has no {name}: it runs the paper's law on "
                                 f"every window (set {key} = false; batched.PAPERS_LAW "
                                 f"switches off all that it refuses)")
        if config.saturation != "scale":
            raise ValueError("the batched law saturates by scaling both commands (saturation "
                             f"= 'scale'), got {config.saturation!r}")  # fmt: skip
        if config.gain_norm is not GainNorm.ERROR:
            raise ValueError("the batched law's gain reads ||e||_inf (gain_norm='error') only")
        gain = config.gain
        if isinstance(gain, AdaptiveGain):
            g = (gain.at_zero, gain.at_infinity, gain.slope_at_zero)
        elif isinstance(gain, ConstantGain):
            g = (gain.value, 0.0, 0.0)
        else:
            raise ValueError(f"the batched law needs an adaptive or constant gain, got {gain!r}")
        law = np.zeros(lk.N_LAW)
        law[lk.L_SPACING] = config.mics.spacing
        law[lk.L_OFFSET] = config.mics.offset
        law[lk.L_DEPTH] = config.estimate.depth
        law[lk.L_LATERAL] = config.estimate.lateral
        law[lk.L_G0], law[lk.L_GINF], law[lk.L_GSLOPE] = g
        law[lk.L_LIN] = config.limits.linear
        law[lk.L_ANG] = config.limits.angular
        law[lk.L_FLOOR] = config.min_energy
        law[lk.L_ILD] = lk.LOG if log_ild else lk.RATIO
        law[lk.L_TASK] = _TASKS[shape]
        self.servo = servo
        self.params = law

    @property
    def limits(self) -> tuple[float, float]:
        """(|u| limit, |omega| limit)."""
        return float(self.params[lk.L_LIN]), float(self.params[lk.L_ANG])

    def commands(
        self,
        energies: np.ndarray,
        desired_energy: np.ndarray,
        desired_rho: np.ndarray | float = 1.0,
        out: np.ndarray | None = None,
    ) -> np.ndarray:
        """(n, 2) commands (u, omega) for (n, 2) energies (left, right) and each robot's E*.

        Non-finite energies (a robot that hit a wall) give a zero command, as the driver
        gives; so does any case where the scalar servo stops.
        """
        e = np.ascontiguousarray(energies, dtype=np.float64)
        if e.ndim != 2 or e.shape[1] != 2:
            raise ValueError(f"energies must have shape (n, 2), got {e.shape}")
        n = e.shape[0]
        e_star = _per_robot(desired_energy, n)
        rho_star = _per_robot(desired_rho, n)
        bad = lk.first_bad_desired(rho_star, e_star)
        if bad == 1:
            raise ValueError("desired_energy must be finite and > 0 for every robot")
        if bad == 2:
            raise ValueError("desired_rho must be finite and > 0 for every robot")
        if out is None:
            out = np.empty((n, 2))
        f = lk.law_serial if numba.get_num_threads() == 1 else lk.law_batch
        f(e, rho_star, e_star, self.params, out)
        return out


def _per_robot(value: np.ndarray | float, n: int) -> np.ndarray:
    """``value`` as a contiguous float64 array of ``n`` values (a scalar or a length-1 array
    repeated; any other shape but (n,) raises ValueError)."""
    a = np.asarray(value, dtype=np.float64)
    if a.shape == (n,):
        return np.ascontiguousarray(a)
    if a.size == 1 and a.ndim <= 1:
        return np.full(n, a.reshape(()))
    return np.ascontiguousarray(np.broadcast_to(a, (n,)))
