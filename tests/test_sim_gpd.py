"""The ``gpd`` backend: gym-pybullet-drones' CtrlAviary flying our URDF (optional extra).

Tests that need gym-pybullet-drones are skipped when it is not installed; the
"not installed" message is tested always.

Agreement tolerance with ``dyn`` (drag and ground effect off, gym-pybullet-drones'
``Physics.PYB``): gym-pybullet-drones applies the rotor forces to the prop *links*, whose
world frames pybullet refreshes only inside ``stepSimulation``; each substep therefore
uses the attitude of the substep before, a lag of ``|w| h`` rad in the thrust direction.
To first order that is an acceleration error ``g |w| h``, i.e. a velocity gap
``<= g h int |w| dt``; the tests allow twice that (the torque directions lag the same
way) plus 1e-6 m/s, and 0.25 m in position over 5 s (measured: 0.07 m/s, 0.035 m).
"""

import math
import sys

import numpy as np
import pytest

from hetnet_uav.config import compose
from hetnet_uav.sim.airframe import Airframe
from hetnet_uav.sim.backends import BackendUnavailable, make_backend
from hetnet_uav.sim.control import CascadedPID

LEVEL = np.array([0.0, 0.0, 0.0, 1.0])
HINT = 'pip install "gym-pybullet-drones @ git+https://github.com/utiasDSL/gym-pybullet-drones.git"'
NO_DRAG_GE = ("physics.drag=false", "physics.ground_effect=false")


def build(backend, m, *overrides):
    cfg = compose([f"physics={backend}", *overrides])
    af = Airframe.from_config(cfg.physics)
    return make_backend(cfg.physics, af, m), af, cfg


def place(b, pos, quat=None, vel=None, rates=None):
    k = len(pos)
    b.set_state(np.arange(k), np.asarray(pos, float), np.tile(LEVEL, (k, 1)) if quat is None else quat,
                np.zeros((k, 3)) if vel is None else vel, np.zeros((k, 3)) if rates is None else rates)


@pytest.fixture
def gpd_installed():
    pytest.importorskip("gym_pybullet_drones")
    from hetnet_uav.sim.backends.gpd import import_gpd

    try:
        import_gpd()
    except BackendUnavailable as exc:  # e.g. its own dependencies (scipy, transforms3d) missing
        pytest.skip(str(exc))


def test_missing_package_fails_in_one_line_with_the_install_command(monkeypatch):
    monkeypatch.setitem(sys.modules, "gym_pybullet_drones", None)  # import raises ImportError
    cfg = compose(["physics=gpd"])
    with pytest.raises(BackendUnavailable) as exc:
        make_backend(cfg.physics, Airframe.from_config(cfg.physics), 2)
    msg = str(exc.value)
    assert HINT in msg and "\n" not in msg and msg.startswith("physics.backend=gpd")


@pytest.mark.optional
def test_mode_gravity_and_urdf_are_ours(gpd_installed):
    from gym_pybullet_drones.utils.enums import Physics

    b, af, cfg = build("gpd", 2)
    assert b.gpd_physics == Physics.PYB_GND_DRAG_DW  # drag and ground effect on (defaults)
    env = b.aviary
    assert env.G == float(cfg.physics.gravity_mps2) and env.M == af.mass_kg and env.KF == af.kf
    assert env.PYB_STEPS_PER_CTRL == int(cfg.physics.substeps)
    assert env.CTRL_FREQ == round(1.0 / float(cfg.physics.dt_s))
    b.close()
    b, _, _ = build("gpd", 2, *NO_DRAG_GE)
    assert b.gpd_physics == Physics.PYB
    b.close()


@pytest.mark.optional
def test_hover_and_free_fall(gpd_installed):
    b, af, cfg = build("gpd", 3, *NO_DRAG_GE)
    g = float(cfg.physics.gravity_mps2)
    hover = math.sqrt(af.mass_kg * g / (4.0 * af.kf))  # m g = 4 kf rpm^2
    z0 = np.array([40.0, 100.0, 250.0])
    place(b, np.c_[np.arange(3) * 10.0, np.zeros(3), z0])
    for _ in range(200):  # 10 s
        b.step(np.full((3, 4), hover))
    assert np.abs(b.pos_m[:, 2] - z0).max() < 0.01  # issue: 0.1 m
    place(b, np.c_[np.arange(3) * 10.0, np.zeros(3), z0])
    for _ in range(20):  # 1 s rotors off
        b.step(np.zeros((3, 4)))
    np.testing.assert_allclose(b.vel_mps[:, 2], -g * 1.0, atol=1e-9)
    assert not b.diverged.any()
    b.close()


@pytest.mark.optional
def test_set_state_subset_and_body_rates(gpd_installed):
    b, _, _ = build("gpd", 3, *NO_DRAG_GE)
    place(b, np.c_[np.arange(3) * 10.0, np.zeros(3), np.full(3, 50.0)])
    roll = np.array([[math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)]])
    b.set_state([2], [[7.0, 8.0, 90.0]], roll, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.5]])
    np.testing.assert_array_equal(b.pos_m[2], [7.0, 8.0, 90.0])
    np.testing.assert_allclose(b.rates_rps[2], [0.0, 0.0, 1.5], atol=1e-12)
    np.testing.assert_allclose(b.aviary.ang_v[2], [0.0, -1.5, 0.0], atol=1e-12)  # world frame: R_x(90) e_z
    np.testing.assert_array_equal(b.pos_m[:2], np.c_[np.arange(2) * 10.0, np.zeros(2), np.full(2, 50.0)])
    b.step(np.zeros((3, 4)))
    np.testing.assert_allclose(b.rates_rps[2], [0.0, 0.0, 1.5], atol=1e-9)  # principal-axis spin persists
    np.testing.assert_allclose(b.pos_m[2, 0], 7.0 + 1.0 * 0.05, atol=1e-9)
    b.close()


@pytest.mark.optional
def test_agrees_with_dyn_closed_loop_5s(gpd_installed):
    m = 3

    def command(k, b, af, cfg):
        if not hasattr(b, "_pid"):
            c = cfg.physics
            b._pid = CascadedPID(c.controller, af, float(c.gravity_mps2), float(c.dt_s), m, bool(c.use_numba))
        v = np.zeros((m, 3))
        if k < 40:
            v[:, 0] = float(cfg.physics.controller.cruise_speed_mps)
        elif k < 70:
            v[:, 1] = -float(cfg.physics.controller.cruise_speed_mps)
        else:
            v[:, 2] = float(cfg.physics.controller.climb_speed_mps)
        return b._pid(b.vel_mps, b.quat_xyzw, b.rates_rps, v).copy()

    trajs = []
    for name in ("dyn", "gpd"):
        b, af, cfg = build(name, m, *NO_DRAG_GE)
        place(b, [[100.0, 500.0, 100.0], [300.0, 500.0, 150.0], [500.0, 500.0, 200.0]])
        traj = []
        for k in range(100):
            b.step(command(k, b, af, cfg))
            traj.append(np.c_[b.pos_m, b.vel_mps, b.rates_rps])
        b.close()
        trajs.append(np.array(traj))
    dyn, gpd = trajs
    g = float(cfg.physics.gravity_mps2)
    h = float(cfg.physics.dt_s) / int(cfg.physics.substeps)
    w_int = np.cumsum(np.linalg.norm(dyn[..., 6:9], axis=-1), axis=0) * float(cfg.physics.dt_s)  # rad
    v_gap = np.linalg.norm(gpd[..., 3:6] - dyn[..., 3:6], axis=-1)
    assert (v_gap <= 2.0 * g * h * w_int + 1e-6).all()
    assert np.abs(gpd[..., :3] - dyn[..., :3]).max() < 0.25
    assert dyn[39, :, 3].min() > 5.0  # it really cruised
