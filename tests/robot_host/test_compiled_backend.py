"""The simulated motor drivers (``MujocoBackend.write_torques``) compiled against the Python reference."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from robot_host.backend import MujocoBackend
from robot_host.biped_model import DEFAULT_GEOMETRY, build_biped_spec


def _backend(implementation: str) -> MujocoBackend:
    spec = build_biped_spec(DEFAULT_GEOMETRY)
    spec.worldbody.add_geom(name="ground", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[5, 5, 0.1])
    model = spec.compile()
    return MujocoBackend(model, mujoco.MjData(model), DEFAULT_GEOMETRY, implementation=implementation)


def test_compiled_motor_drivers_equal_the_reference():
    ref, fast = _backend("python"), _backend("compiled")
    assert fast._kernels is not None and ref._kernels is None
    rng = np.random.default_rng(11)
    limits = np.array(DEFAULT_GEOMETRY.torque_limits_nm * 2)
    saturated_on_line = 0
    for _ in range(2000):
        qvel = rng.uniform(-14.0, 14.0, size=ref.data.qvel.shape)  # beyond no-load speed too
        tau = rng.uniform(-1.3, 1.3, size=8) * limits
        ref.data.qvel[:] = qvel
        fast.data.qvel[:] = qvel
        ref.write_torques(tau)
        fast.write_torques(tau)
        assert np.array_equal(ref.data.ctrl, fast.data.ctrl)
        saturated_on_line += int(np.any((np.abs(fast.data.ctrl) < np.abs(tau)) & (np.abs(fast.data.ctrl) < limits)))
    assert saturated_on_line > 100   # the DC-motor line was exercised, not only the peak clip


@pytest.mark.parametrize("bad", [np.full(8, np.nan), np.array([0.0] * 7 + [np.inf]), np.zeros(7)])
def test_compiled_motor_drivers_refuse_bad_torques(bad):
    fast = _backend("compiled")
    fast.data.ctrl[:] = 1.0
    with pytest.raises(ValueError, match="finite"):
        fast.write_torques(bad)
    assert np.all(fast.data.ctrl == 1.0)   # nothing written
