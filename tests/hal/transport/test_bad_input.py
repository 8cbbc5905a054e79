"""The device-boundary table: every bad request gets ``ok: false`` naming the problem, the arm does
not move, and the device answers a good request afterwards."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import pytest
import zenoh

from hal.messages import MAX_PAYLOAD_BYTES, GripperCommand, JointState, JointTrajectory, MessageError
from hal.robot import HOME_Q

if TYPE_CHECKING:
    from tests.hal.helpers import RecordingWorld
    from tests.hal.transport.helpers import Served

SCHEMA = JointTrajectory.SCHEMA
Q0 = list(HOME_Q)


def _with(q0: list[float], j: int, value: Any) -> list[Any]:
    q = list(q0)
    q[j] = value
    return q


def _json(points: Any, schema: str = SCHEMA) -> bytes:
    return json.dumps({"schema": schema, "points": points}).encode()


# name -> (payload builder from the current q, text the error must contain)
CASES: dict[str, tuple[Callable[[list[float]], bytes], str]] = {
    "nan": (lambda q: _json([{"t": 0, "q": q}, {"t": 1, "q": _with(q, 1, float("nan"))}]),
            "NaN is not a JSON number"),
    "inf": (lambda q: _json([{"t": 0, "q": q}, {"t": 1, "q": q}]).replace(b"1, \"q\"", b"1e999, \"q\""),
            "not finite"),
    "wrong_joint_count": (lambda q: _json([{"t": 0, "q": q[:5]}]), "expected 6 values"),
    "position_outside_limits": (lambda q: _json([{"t": 0, "q": q}, {"t": 10, "q": _with(q, 2, 3.3)}]),
                                "outside the limits"),
    "velocity_qd_above_limit": (lambda q: _json([{"t": 0, "q": q, "qd": [0] * 6},
                                                 {"t": 1, "q": q, "qd": [0, 0, 0, 4.0, 0, 0]}]),
                                "exceeds the limit"),
    "velocity_between_points_above_limit": (lambda q: _json([{"t": 0, "q": q},
                                                             {"t": 0.1, "q": _with(q, 0, q[0] + 1.0)}]),
                                            "velocity limit"),
    "non_increasing_times": (lambda q: _json([{"t": 0, "q": q}, {"t": 1, "q": q}, {"t": 1, "q": q}]),
                             "increase strictly"),
    "first_time_not_zero": (lambda q: _json([{"t": 0.5, "q": q}]), "t=0"),
    "empty_points": (lambda q: _json([]), "empty"),
    "points_not_a_list": (lambda q: _json({"t": 0, "q": q}), "points"),
    "point_without_q": (lambda q: _json([{"t": 0}]), "points[0].q"),
    "unknown_schema_version": (lambda q: _json([{"t": 0, "q": q}], "shoepack.joint_trajectory/2"),
                               "unsupported schema version"),
    "wrong_schema": (lambda q: _json([{"t": 0, "q": q}], "shoepack.gripper_command/1"), "wrong schema"),
    "missing_schema": (lambda q: json.dumps({"points": [{"t": 0, "q": q}]}).encode(), "no 'schema'"),
    "malformed_json": (lambda q: b'{"schema": "shoepack.joint_trajectory/1", "points": [', "not valid JSON"),
    "not_an_object": (lambda q: b"[1, 2, 3]", "JSON object"),
    "binary_garbage": (lambda q: bytes(range(256)), "not valid JSON"),
    "empty_payload": (lambda q: b"", "not valid JSON"),
    "oversized_payload": (lambda q: b" " * (MAX_PAYLOAD_BYTES + 1) + _json([{"t": 0, "q": q}]), "exceeds the limit"),
    "joint_value_as_text": (lambda q: _json([{"t": 0, "q": _with(q, 0, str(q[0]))}]), "points[0].q[0]: expected a number"),
    "joint_value_as_boolean": (lambda q: _json([{"t": 0, "q": q}, {"t": 1, "q": _with(q, 5, True)}]),
                               "points[1].q[5]: expected a number, got True"),
    "velocities_as_text": (lambda q: _json([{"t": 0, "q": q, "qd": ["0"] * 6}]), "expected a number, got '0'"),
    "time_as_text": (lambda q: _json([{"t": "0", "q": q}]), "expected a number"),
    "integer_of_400_digits": (lambda q: _json([{"t": 0, "q": q}, {"t": 10 ** 399, "q": q}]), "400 digits"),
    "integer_of_5000_digits": (lambda q: _json([{"t": 0, "q": q}]).replace(b'"t": 0', b'"t": ' + b"9" * 5000),
                               "5000 digits"),
    "nested_100000_deep": (lambda q: _json([{"t": 0, "q": q}]).replace(b'"t": 0', b'"t": ' + b"[" * 100_000
                                                                         + b"]" * 100_000), "nested too deep"),
    "first_point_away_from_current_q": (lambda q: _json([{"t": 0, "q": _with(q, 4, q[4] + 0.1)},
                                                         {"t": 1, "q": _with(q, 4, q[4] + 0.1)}]),
                                        "away from the arm's current position"),
}


def _raw_execute(session: zenoh.Session, key: str, payload: bytes) -> dict[str, Any]:
    replies = list(session.get(key, payload=payload, timeout=5.0))
    assert len(replies) == 1 and replies[0].ok is not None
    reply = json.loads(replies[0].ok.payload.to_bytes())
    assert isinstance(reply, dict)
    return reply


@pytest.mark.parametrize("case", sorted(CASES))
def test_bad_trajectory_is_refused_by_name_and_the_arm_keeps_still_and_serving(
        served: Served, case: str, ramp: Callable[..., JointTrajectory]) -> None:
    build, expected = CASES[case]
    before = served.station.arm.read_state()
    reply = _raw_execute(served.client_session, served.keys.arm_execute, build(list(before.q)))
    assert reply["ok"] is False and reply["schema"] == "shoepack.reply/1"
    assert expected in reply["error"], reply["error"]
    after = served.station.arm.read_state()
    assert after.q == before.q and served.world.motions == []
    # Still serving: a good trajectory runs.
    final = served.arm.execute(ramp(after.q, (0.1, 0, 0, 0, 0, 0), 0.5))
    assert np.allclose(final.q, np.asarray(after.q) + (0.1, 0, 0, 0, 0, 0))
    assert len(served.world.motions) == 1


def test_bad_trajectory_is_refused_by_the_sim_arm_itself_without_a_server(
        recording_world: type[RecordingWorld]) -> None:
    """The arm's own check (not only the server's) keeps it still: the same cases straight to SimArm."""
    from hal.interfaces import CommandRefusedError
    from hal.robot import default_robot
    from hal.sim.clock import SimClock
    from hal.sim.devices import SimArm

    world = recording_world()
    with SimArm(default_robot(), world, SimClock()) as arm:
        for build, expected in (CASES["position_outside_limits"], CASES["velocity_qd_above_limit"],
                                CASES["velocity_between_points_above_limit"],
                                CASES["first_point_away_from_current_q"]):
            traj = JointTrajectory.from_json(json.loads(build(Q0)))
            with pytest.raises(CommandRefusedError, match=expected):
                arm.execute(traj)
        assert arm.read_state().q == tuple(Q0) and world.motions == []


@pytest.mark.parametrize(("payload", "expected"), [
    (b'{"schema": "shoepack.gripper_command/1", "close": "true"}', "close: expected true or false"),
    (b'{"schema": "shoepack.gripper_command/1", "close": true, "pressure": "1"}', "pressure: expected a number"),
    (b'{"schema": "shoepack.gripper_command/1", "close": true, "pressure": ' + b"1" * 400 + b"}", "400 digits"),
    (b'{"schema": "shoepack.gripper_command/1", "close": ' + b"[" * 100_000 + b"]" * 100_000 + b"}",
     "nested too deep"),
])
def test_bad_gripper_commands_are_refused_by_name_and_the_gripper_keeps_serving(
        served: Served, payload: bytes, expected: str) -> None:
    reply = _raw_execute(served.client_session, served.keys.gripper_command, payload)
    assert reply["ok"] is False and expected in reply["error"], reply
    assert served.world.gripper_calls == []
    assert served.gripper.command(GripperCommand(close=True)).closed  # still serving


@pytest.mark.parametrize(("fields", "expected"), [
    ({"wrench": [1.0, 2.0, 3.0]}, "wrench: expected 6 values"),
    ({"wrench": [0.0, 0.0, float("nan"), 0.0, 0.0, 0.0]}, "wrench[2]"),
    ({"safety_bits": -1}, "safety_bits: expected a non-negative integer"),
    ({"safety_bits": "normal"}, "safety_bits: expected a non-negative integer"),
])
def test_a_malformed_measured_field_of_an_arm_state_is_refused_by_name(fields: dict[str, object],
                                                                       expected: str) -> None:
    state = {"schema": JointState.SCHEMA, "q": [0.0] * 6, "mode": "idle", "stamp": 1.0, **fields}
    with pytest.raises(MessageError) as err:
        JointState.from_json(state)
    assert expected in str(err.value)


def test_the_measured_fields_of_a_real_arm_round_trip_and_the_simulated_arm_leaves_them_out() -> None:
    measured = JointState((0.0,) * 6, wrench=(1.0, 2.0, 3.0, 0.1, 0.2, 0.3), safety_bits=1)
    assert JointState.from_json(measured.to_json()) == measured
    assert set(JointState((0.0,) * 6).to_json()) == {"schema", "q", "qd", "mode", "stamp"}
