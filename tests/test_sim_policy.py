"""ONNX policies (kneedesign.sim.policy): the observation vector from a known state (frames, signs,
joint order), targets = default + scale * action, and a zero policy holds the default pose as hold does."""

import math

import numpy as np
import pytest

onnx = pytest.importorskip("onnx")
pytest.importorskip("onnxruntime")
from onnx import TensorProto, helper  # noqa: E402

from kneedesign.errors import InputFileError  # noqa: E402
from kneedesign.sim.control import HoldController, Observation, make_controller  # noqa: E402
from kneedesign.sim.engine import Case, load_model, run_cases  # noqa: E402
from kneedesign.sim.policy import PolicyController, load_policy_spec, observation_vector  # noqa: E402
from kneedesign.sim.postures import resting_posture  # noqa: E402

MJCF_JOINTS = tuple(f"{leg}_{j}" for leg in ("LF", "RF", "LH", "RH") for j in ("HAA", "HFE", "KFE"))


def linear_policy(path, weight: np.ndarray, bias: np.ndarray):
    """An ONNX model y = x W + b with a dynamic batch axis."""
    d_in, d_out = weight.shape
    graph = helper.make_graph(
        [helper.make_node("MatMul", ["obs", "W"], ["xw"]), helper.make_node("Add", ["xw", "b"], ["actions"])],
        "linear", [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["batch", d_in])],
        [helper.make_tensor_value_info("actions", TensorProto.FLOAT, ["batch", d_out])],
        [helper.make_tensor("W", TensorProto.FLOAT, weight.shape, weight.astype(np.float32).ravel().tolist()),
         helper.make_tensor("b", TensorProto.FLOAT, bias.shape, bias.astype(np.float32).ravel().tolist())])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return path


def known_observation() -> Observation:
    """One robot: base yawed +90 deg, moving along world +x at 1 m/s, yawing at 0.5 rad/s, on a 30 deg
    rotated-gravity slope (uphill +x world); joints at default + 0.01 * (index + 1) (MJCF order)."""
    a = math.radians(30.0)
    j = np.arange(12)
    default = load_policy_spec("legged_gym_anymal_c_flat").default_joint_pos_rad
    spec_order = load_policy_spec("legged_gym_anymal_c_flat").joint_order
    q_default_mjcf = np.array([default[spec_order.index(n)] for n in MJCF_JOINTS])
    half = math.pi / 4
    return Observation(
        time_s=np.array([1.0]), base_pos_m=np.zeros((1, 3)), base_quat_wxyz=np.array([[math.cos(half), 0, 0, math.sin(half)]]),
        base_lin_vel_w_m_s=np.array([[1.0, 0.0, 0.0]]), base_ang_vel_w_rad_s=np.array([[0.0, 0.0, 0.5]]),
        base_lin_vel_b_m_s=np.array([[0.0, -1.0, 0.0]]), base_ang_vel_b_rad_s=np.array([[0.0, 0.0, 0.5]]),
        projected_gravity_b=np.array([[0.0, math.sin(a), -math.cos(a)]]),
        joint_pos_rad=(q_default_mjcf + 0.01 * (j + 1))[None], joint_vel_rad_s=(0.1 * (j + 1))[None],
        foot_contact=np.ones((1, 4), bool), knee_contact=np.zeros((1, 4), bool), foot_force_n=np.zeros((1, 4)),
        knee_force_n=np.zeros((1, 4)), command=np.array([[0.5, -0.2, 0.3]]), last_targets_rad=np.zeros((1, 12)),
        joint_names=MJCF_JOINTS)


def test_legged_gym_observation_vector_by_hand():
    spec = load_policy_spec("legged_gym_anymal_c_flat")
    assert spec.obs_size == 48 and spec.action_scale == 0.5 and spec.control_hz == 50.0
    obs = known_observation()
    perm = np.array([MJCF_JOINTS.index(n) for n in spec.joint_order])
    last = np.arange(12)[None] * -0.1
    v = observation_vector(spec, obs, perm, last)[0]
    a = math.radians(30.0)
    np.testing.assert_allclose(v[0:3], [0.0, -2.0, 0.0])  # world +x is base -y, scale 2
    np.testing.assert_allclose(v[3:6], [0.0, 0.0, 0.125])  # 0.5 rad/s x 0.25
    np.testing.assert_allclose(v[6:9], [0.0, math.sin(a), -math.cos(a)])  # downhill (world -x) is base +y
    np.testing.assert_allclose(v[9:12], [1.0, -0.4, 0.075])  # commands x (2, 2, 0.25)
    # legged_gym order LF LH RF RH: its 4th joint (LH_HAA) is the MJCF's 7th (index 6)
    mjcf_index = np.array([MJCF_JOINTS.index(n) for n in spec.joint_order])
    np.testing.assert_allclose(v[12:24], 0.01 * (mjcf_index + 1), atol=1e-12)  # dof_pos - default
    np.testing.assert_allclose(v[24:36], 0.05 * 0.1 * (mjcf_index + 1), atol=1e-12)  # dof_vel x 0.05
    np.testing.assert_allclose(v[36:48], last[0])


def test_a_linear_onnx_policy_sees_that_vector_and_targets_are_default_plus_scale_action(tmp_path):
    spec = load_policy_spec("legged_gym_anymal_c_flat")
    obs = known_observation()
    # actions_i = obs[12 + i] (the dof_pos terms) + 0.1 i
    w = np.zeros((48, 12))
    w[12 + np.arange(12), np.arange(12)] = 1.0
    bias = 0.1 * np.arange(12)
    ctl = PolicyController(linear_policy(tmp_path / "lin.onnx", w, bias), spec)
    ctl.reset(obs, [Case()])
    targets = ctl(obs)
    perm = np.array([MJCF_JOINTS.index(n) for n in spec.joint_order])
    action = observation_vector(spec, obs, perm, np.zeros((1, 12)))[0, 12:24] + bias  # spec order
    expect_spec = np.asarray(spec.default_joint_pos_rad) + 0.5 * action
    np.testing.assert_allclose(targets[0, perm], expect_spec, rtol=0, atol=1e-6)  # float32 inside the model
    # the next call feeds the last (raw) action back
    again = observation_vector(spec, obs, perm, ctl._last)
    np.testing.assert_allclose(again[0, 36:48], action, atol=1e-6)


def test_a_zero_policy_holds_the_default_pose_exactly_as_hold_does(paper_build, tmp_path):
    spec = load_policy_spec("legged_gym_anymal_c_flat")
    scene = paper_build.out_dir / "mjcf" / "scene.xml"
    posture = resting_posture(load_model(scene), "legged_gym_default", dict(zip(spec.joint_order, spec.default_joint_pos_rad)))
    case = Case(name="default", posture=posture, hold_kp_nm_rad=2000.0, command=(0.5, 0.0, 0.0))
    zero = linear_policy(tmp_path / "zero.onnx", np.zeros((48, 12)), np.zeros(12))
    (held,) = run_cases(scene, [case], duration_s=1.0, keep_trace=True, controller=HoldController())
    (policy,) = run_cases(scene, [case], duration_s=1.0, keep_trace=True,
                          controller=make_controller("policy", policy=zero, spec="legged_gym_anymal_c_flat"))
    assert held.status == "ok" and policy.metrics() == held.metrics()
    np.testing.assert_array_equal(policy.trace.qpos, held.trace.qpos)


def test_bad_specs_and_files_are_refused(tmp_path):
    with pytest.raises(InputFileError, match="not a shipped spec .*legged_gym_anymal_c_flat"):
        load_policy_spec("no_such_spec")
    bad = tmp_path / "bad.toml"
    bad.write_text('control_hz = 50\naction_scale = 0.5\njoint_order = ["a"]\n[[observation]]\nterm = "elbow"\n')
    with pytest.raises(InputFileError, match=r"bad.toml: observation\[0\]: term 'elbow' is not valid"):
        load_policy_spec(bad)
    wide = linear_policy(tmp_path / "wide.onnx", np.zeros((50, 12)), np.zeros(12))
    with pytest.raises(InputFileError, match="input width 50"):
        PolicyController(wide, "legged_gym_anymal_c_flat")
    with pytest.raises(InputFileError, match="not found"):
        PolicyController(tmp_path / "missing.onnx", "legged_gym_anymal_c_flat")
