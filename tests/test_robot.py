"""The unicycle robot: exact arc integration and microphone positions."""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import auralservo as asv
from auralservo.simulation.robot import Unicycle

finite = st.floats(min_value=-10, max_value=10, allow_nan=False)


@settings(max_examples=100, deadline=None)
@given(x=finite, y=finite, theta=st.floats(-math.pi, math.pi), offset=finite,
       spacing=st.floats(0.05, 1.0))  # fmt: skip
def test_microphones_xyz_agree_with_the_geometry_module(x, y, theta, offset, spacing):
    mics = asv.MicPair(spacing=spacing, offset=offset, height=0.7)
    xyz = Unicycle(mics).microphones_xyz(np.array([x, y, theta]))
    left, right = asv.mic_positions((x, y, theta), mics)
    assert np.allclose(xyz[0, :2], left, atol=1e-12) and np.allclose(xyz[1, :2], right, atol=1e-12)
    assert np.all(xyz[:, 2] == 0.7)


@settings(max_examples=50, deadline=None)
@given(u=st.floats(-1, 1), omega=st.floats(-2, 2), theta=st.floats(-math.pi, math.pi))
def test_integration_is_the_exact_arc(u, omega, theta):
    robot = Unicycle()
    pose = np.array([0.3, -0.2, theta])
    end = robot.integrate(pose, (u, omega), 0.5)
    fine = pose.copy()
    n = 2000
    for _ in range(n):  # midpoint rule on a fine grid
        mid = fine[2] + 0.5 * omega * 0.5 / n
        fine = fine + np.array([u * math.cos(mid), u * math.sin(mid), omega]) * 0.5 / n
    assert np.allclose(end[:2], fine[:2], atol=1e-7)
    assert math.isclose(math.cos(end[2]), math.cos(fine[2]), abs_tol=1e-9)
    assert math.isclose(math.sin(end[2]), math.sin(fine[2]), abs_tol=1e-9)
