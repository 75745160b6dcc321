import math
import os

# The suite runs on two xdist workers, one per core: each steps its worlds on one numba
# thread (read when numba is first imported, so before anything imports it), instead of
# two workers of two threads each on two cores. The parallel kernels are checked on two
# threads, in processes of their own, by test_batched_threads.py.
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

import auralservo as asv  # noqa: E402


@pytest.fixture(scope="session")
def pulse():
    """A private PulseAudio server with a 48 kHz stereo null sink (see pulse_server.py).

    A missing system package fails the test in CI and skips it elsewhere, saying how to
    install it.
    """
    import pulse_server

    missing = pulse_server.missing_parts()
    if missing:
        message = pulse_server.install_hint(missing)
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    server = pulse_server.start_server()
    yield server
    server.stop()


def pose_seeing_source(source_xy, distance, bearing, mics):
    """Robot pose whose mic midpoint is ``distance`` from the source at ``bearing`` (rad,
    counter-clockwise from the robot's forward axis)."""
    # Put M on the +x side of the source; the direction from M to the source is pi.
    theta = math.pi - bearing
    m = np.asarray(source_xy, dtype=float) + np.array([distance, 0.0])
    r = m - mics.offset * np.array([math.cos(theta), math.sin(theta)])
    return asv.Pose(r[0], r[1], theta)


@pytest.fixture
def mics():
    return asv.MicPair(spacing=0.31, offset=0.30)


# Property tests explore new examples locally; in CI they replay a fixed, derandomized set
# so that a run on a clean checkout is reproducible.
if os.environ.get("CI"):
    settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
    settings.load_profile("ci")
