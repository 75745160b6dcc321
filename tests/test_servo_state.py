"""The servo tells the truth about its state: its configuration is immutable, its desired
features are explicit, and they are part of its repr, its equality and its copies."""

from __future__ import annotations

import copy
import dataclasses
import math
import pickle

import pytest

import auralservo as asv


def taught(energy: float, rho: float = 1.0, **kw) -> asv.Servo:
    servo = asv.Servo(asv.MicPair(), **kw)
    servo.set_desired(rho=rho, energy=energy)
    return servo


def test_repr_shows_the_desired_features():
    text = repr(taught(2.5, rho=1.25))
    assert "'rho': 1.25" in text and "'energy': 2.5" in text
    assert "task='ild+energy'" in text


def test_servos_with_different_desired_energies_differ():
    a, b = taught(1.0), taught(2.0)
    assert a != b
    assert a == taught(1.0)
    assert taught(1.0, rho=2.0) != a


def test_servos_differ_by_configuration():
    assert taught(1.0) != taught(1.0, ild="log")
    assert taught(1.0) != taught(1.0, limits=asv.VelocityLimits(0.2, 1.0))


def test_a_servo_is_not_hashable_since_its_desired_features_change():
    with pytest.raises(TypeError):
        hash(taught(1.0))


@pytest.mark.parametrize(
    "clone", [copy.copy, copy.deepcopy, lambda s: pickle.loads(pickle.dumps(s))]
)
def test_copies_keep_the_desired_features(clone):
    servo = taught(3.0, rho=1.5)
    twin = clone(servo)
    assert twin == servo and twin.desired == {"rho": 1.5, "energy": 3.0}
    assert twin.step(left=1.0, right=2.0) == servo.step(left=1.0, right=2.0)
    twin.set_desired(rho=1.0, energy=9.0)  # changing the copy leaves the original alone
    assert servo.desired == {"rho": 1.5, "energy": 3.0}


def test_replace_changes_configuration_and_keeps_the_desired_features():
    servo = taught(3.0, rho=1.5)
    slower = servo.replace(limits=asv.VelocityLimits(0.1, 0.2))
    assert slower.desired == servo.desired
    assert slower.limits == asv.VelocityLimits(0.1, 0.2)
    logged = servo.replace(ild="log")
    assert logged.task.names == ("log_rho", "energy") and logged.desired == servo.desired
    assert logged.replace(ild="ratio").task.names == ("rho", "energy")


def test_the_configuration_is_immutable():
    servo = taught(1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        servo.config.gain = asv.ConstantGain(1.0)  # type: ignore[misc]
    with pytest.raises(AttributeError):
        servo.mics = asv.MicPair(spacing=0.2)  # type: ignore[misc]


def test_the_task_carries_the_desired_features():
    servo = taught(4.0, rho=2.0)
    rho_feature, energy_feature = servo.task.features
    assert rho_feature.desired == 2.0 and energy_feature.desired == 4.0
    assert servo.config.task.features[1].desired is None  # the template is untouched


def test_set_desired_keeps_an_energy_taught_earlier():
    servo = taught(4.0)
    servo.set_desired(rho=2.0)
    assert servo.desired == {"rho": 2.0, "energy": 4.0}


def test_set_desired_refuses_a_key_that_no_feature_takes():
    with pytest.raises(ValueError, match="no feature of this task takes a desired 'z'"):
        taught(1.0).set_desired(rho=1.0, z=1.0)


def test_teach_learns_rho_unless_given():
    servo = asv.Servo(asv.MicPair())
    servo.teach(left=1.0, right=2.0, rho=None)
    assert servo.desired == {"rho": 2.0, "energy": 1.5}
    assert math.isclose(servo.step(left=1.0, right=2.0).error[0], 0.0)


def _with_every_option() -> asv.Servo:
    from auralservo.core.feedforward import FeedForward
    from auralservo.core.frontback import FrontBackProbe
    from auralservo.sensing.activity import ActivityDetector

    servo = asv.Servo(asv.MicPair(), saturation="clip", feedforward=FeedForward(),
                      activity=ActivityDetector(subtract=True),
                      frontback=FrontBackProbe())  # fmt: skip
    servo.set_desired(rho=1.0, energy=1.0)
    return servo


def test_the_options_state_is_reset_shown_compared_and_copied():
    servo, fresh = _with_every_option(), _with_every_option()
    for text in ("feedforward_state=", "activity_state=", "frontback_state=",
                 "saturation='clip'"):  # fmt: skip
        assert text in repr(servo)
    for level in [0.01] * 3 + [0.5, 0.6, 0.7, 0.8] * 15:
        servo.step(left=level, right=0.9 * level)
    assert servo != fresh and servo.desired == fresh.desired
    for clone in (copy.copy, copy.deepcopy, lambda s: pickle.loads(pickle.dumps(s))):
        twin = clone(servo)
        assert twin == servo and repr(twin) == repr(servo)
        assert twin.step(left=0.7, right=0.6) == servo.step(left=0.7, right=0.6)
        twin.step(left=0.9, right=0.6)
        assert twin != servo  # the copy's state is its own
    servo.reset()
    assert servo == fresh
    replaced = servo.replace(saturation="scale")
    assert replaced.config.feedforward == servo.config.feedforward and replaced != servo
