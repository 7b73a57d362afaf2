"""Closed-form leg IK: exact round trips over the workspace, and FK equal to MuJoCo's own kinematics."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from kneedesign.gaits import LegChain, forward, inverse, jacobian, longest_kfe_rad, shank_point_m


def _model(build) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_path(str(build.out_dir / build.design_json["files"]["mjcf"]))


@pytest.fixture(scope="module", params=["paper", "stock"])
def robot(request):
    build = request.getfixturevalue(f"{request.param}_build")
    model = _model(build)
    return model, LegChain.from_model(model)


def _random_q(model, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = model.jnt_range[1:13].T.reshape(2, 4, 3)   # joints after the free joint, legs in LEGS order
    lo, hi = np.maximum(lo, -np.pi), np.minimum(hi, np.pi)
    return lo + (hi - lo) * rng.random((n, 4, 3))


def test_forward_equals_mujoco_kinematics(robot):
    model, chain = robot
    foot = shank_point_m(model, "foot")
    data = mujoco.MjData(model)
    site_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"{leg}_foot") for leg in ("LF", "RF", "LH", "RH")]
    qs = _random_q(model, 50)
    for q in qs:
        data.qpos[:] = 0
        data.qpos[3] = 1.0                       # base at the origin, identity attitude: base frame = world
        data.qpos[7:19] = q.ravel()
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(forward(chain, q, foot), data.site_xpos[site_ids], atol=1e-12)


@pytest.mark.parametrize("site", ["foot", "knee"])
def test_inverse_then_forward_is_exact_over_the_workspace(robot, site):
    model, chain = robot
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"LF_{site}") < 0:
        pytest.skip(f"no {site} sites on this robot")
    point = shank_point_m(model, site)
    q = _random_q(model, 2000, seed=1)
    p = forward(chain, q, point)
    sign = np.sign(np.sin(q[..., 2] - longest_kfe_rad(chain, point)))
    q_back, ok = inverse(chain, p, point, sign, q_kfe=q[..., 2])
    assert ok.all()
    np.testing.assert_allclose(forward(chain, q_back, point), p, atol=1e-9)
    # the joint angles come back too wherever the point lies below the HAA axis in the hip frame (the branch the
    # inverse takes; above it the other HAA solution reaches the same point, which the check above covers)
    in_hip = forward(LegChain(0 * chain.haa_origin_m, chain.hfe_offset_m, chain.kfe_offset_m),
                     q * np.array([0.0, 1.0, 1.0]), point)
    below = in_hip[..., 2] < -1e-6
    assert below.mean() > 0.3          # not a vacuous check
    err = np.abs(np.arctan2(np.sin(q_back - q), np.cos(q_back - q)))
    assert err[below].max() < 1e-9


def test_unreachable_targets_are_flagged_and_clipped(robot):
    model, chain = robot
    foot = shank_point_m(model, "foot")
    stand = forward(chain, np.zeros((4, 3)), foot)
    far = stand + np.array([0.0, 0.0, -1.0])          # a metre further down: beyond reach
    q, ok = inverse(chain, far, foot, np.array([-1, -1, 1, 1]))
    assert not ok.any()
    assert np.isfinite(q).all()


def test_jacobian_equals_central_differences_of_forward(robot):
    model, chain = robot
    foot = shank_point_m(model, "foot")
    q = _random_q(model, 200, seed=2)
    jac = jacobian(chain, q, foot)
    h = 1e-6
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = h
        fd = (forward(chain, q + dq, foot) - forward(chain, q - dq, foot)) / (2 * h)
        np.testing.assert_allclose(jac[..., j], fd, atol=1e-8)


def test_fixed_point_ik_and_joint_torques_agree_with_inverse_and_the_jacobian(robot):
    """The per-controller IK (constants folded once) gives inverse()'s angles; J^T F without J is J^T F; and
    J^T F is the virtual-work torque: the power tau . qdot equals F . (d p / dt) along a joint path."""
    from kneedesign.gaits.kinematics import FixedPointIK, joint_torques_nm
    model, chain = robot
    point = shank_point_m(model, "foot")
    sign = np.array([-1.0, -1.0, 1.0, 1.0])
    q = _random_q(model, 300, seed=3)
    p = forward(chain, q, point)
    want, ok_want = inverse(chain, p, point, sign)
    got, ok = FixedPointIK(chain, point, sign)(p)
    assert (ok == ok_want).all()
    np.testing.assert_allclose(np.angle(np.exp(1j * (got - want))), 0.0, atol=1e-9)
    force = np.random.default_rng(4).normal(size=q.shape) * 100.0
    tau = joint_torques_nm(chain, q, point, force)
    np.testing.assert_allclose(tau, np.einsum("blij,bli->blj", jacobian(chain, q, point), force), atol=1e-12)
    dq = np.random.default_rng(5).normal(size=q.shape) * 1e-6
    dp = forward(chain, q + dq, point) - forward(chain, q - dq, point)
    np.testing.assert_allclose((tau * 2 * dq).sum(-1), (force * dp).sum(-1), rtol=1e-6, atol=1e-9)
