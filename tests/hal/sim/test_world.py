"""CellWorld: combinations, grasp/carry/release by scripted joint motions, ground-truth checks."""

import numpy as np
import pinocchio as pin
import pytest

from domain.catalogue import load_box, load_shoe
from domain.scene import COMBINATIONS, Handedness, ShoePose, ShoeState, VisibleSide
from hal.robot import HOME_Q, RobotDescription
from hal.sim.world import CellWorld

ROBOT = RobotDescription()


def ik(q0: np.ndarray, position: list[float]) -> np.ndarray:
    """Tiny damped least-squares IK keeping the TCP orientation of q0 (test helper)."""
    data = ROBOT.create_data()
    q = np.array(q0, dtype=float)
    target = pin.SE3(ROBOT.tcp_pose(q, data)[:3, :3], np.array(position))
    for _ in range(200):
        pin.framesForwardKinematics(ROBOT.model, data, q)
        err = pin.log6(data.oMf[ROBOT.tcp_frame_id].actInv(target)).vector
        if np.linalg.norm(err) < 1e-8:
            break
        jac = pin.computeFrameJacobian(ROBOT.model, data, q, ROBOT.tcp_frame_id, pin.LOCAL)
        q = q + jac.T @ np.linalg.solve(jac @ jac.T + 1e-8 * np.eye(6), err)
    return q


def move(world: CellWorld, q0: np.ndarray, q1: np.ndarray, duration: float = 1.0) -> np.ndarray:
    t = np.linspace(0.0, duration, int(duration / 0.008) + 1)
    world.on_arm_motion(t, q0 + (q1 - q0) * (t / duration)[:, None])
    return q1


def make_world(name: str = "sports", seed: int = 1) -> CellWorld:
    shoe = load_shoe(name)
    return CellWorld(shoe, load_box(shoe.default_box), robot=ROBOT, seed=seed, renderer=lambda s: (None, None))


@pytest.mark.parametrize("combo", COMBINATIONS)
def test_reset_sets_up_every_combination(combo: str) -> None:
    world = make_world()
    world.reset(combo)
    shoes = world.dump()["shoes"]
    states = sorted(s["state"] for s in shoes)
    assert states == sorted(p.split("-")[0] for p in combo.split("+"))
    if combo == "side+side-io":
        assert {s["visible_side"] for s in shoes} == {"inside", "outside"}
    if combo == "side+side-same":
        assert len({s["visible_side"] for s in shoes}) == 1
    assert not any(s["in_box"] for s in shoes)
    world2 = make_world()
    world2.reset(combo)
    assert world2.dump() == world.dump()  # same seed, same scene


def test_no_bottom_state_combinations_refused() -> None:
    with pytest.raises(ValueError, match="no stable bottom"):
        make_world("high_heel").reset("top+bottom")


def _drop_top_shoe_at_p_c(world: CellWorld, index: int) -> bool:
    """Grasp shoe ``index`` as a top shoe under the home TCP, carry it up and release it ~10 mm inside wall C.

    Returns whether the gripper still holds something after the release (it should not).
    """
    q = np.array(HOME_Q)
    tcp = ROBOT.tcp_pose(q)
    hand = world.snapshot().shoes[index].handedness
    z0 = world.snapshot().shoes[index].pose.position[2]
    world.place_shoe(index, ShoePose.on_table(tcp[0, 3], tcp[1, 3], 0.0, ShoeState.TOP, None, hand, z=z0))
    top = float(world._world_hull(world._shoes[index])[:, 2].max())
    q = move(world, q, ik(q, [tcp[0, 3], tcp[1, 3], top - 0.01]))
    assert world.on_gripper(True, q)
    grip_dz = (top - 0.01) - z0
    q = move(world, q, ik(q, [0.55, 0.20, 0.30]), 1.5)
    held = world.snapshot().shoes[index]
    assert held.held and held.pose.position[2] > 0.15
    box = world.box
    p_c = box.keypoints()["P_C"]
    q = move(world, q, ik(q, [p_c[0], p_c[1] + 0.010, box.size[2] + 0.003 + 0.0015 + grip_dz]))
    return world.on_gripper(False, q)


def test_grasp_carry_release_on_the_rim_reorients_into_the_box() -> None:
    """The second-shoe target: a top-state shoe released ~10 mm inside wall C tips in with Z towards B."""
    world = make_world()
    world.reset("top+side")
    index = next(i for i, s in enumerate(world.snapshot().shoes) if s.state is ShoeState.TOP)
    assert not _drop_top_shoe_at_p_c(world, index)
    shoe = world.snapshot().shoes[index]
    assert shoe.in_box and shoe.state is ShoeState.SIDE
    assert float(shoe.pose.z_axis @ world.box.y_axis) > 0.7


def test_gripper_far_from_a_shoe_grasps_nothing() -> None:
    world = make_world()
    world.reset("top+top")
    q = np.array(HOME_Q)
    assert not world.on_gripper(True, ik(q, [0.9, 0.5, 0.05]))


def test_checks_of_the_packed_arrangement() -> None:
    world = make_world()
    world.reset("side+side-io")
    box = world.box
    _length, width, _height = box.size
    y_b = box.center[1] + width / 2
    y_c = box.center[1] - width / 2
    shoe = world.shoe_model
    # First: sole against wall B, Z = -Y_box, X = +X_box; second: sole against wall C, Z = +Y_box, X = -X_box.
    left = world._shoes[0].handedness
    first = ShoePose.from_matrix(np.array([box.center[0], y_b - 0.003, shoe.width / 2 + 0.003]),
                                 np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]]))
    second = ShoePose.from_matrix(np.array([box.center[0], y_c + 0.003, shoe.width / 2 + 0.003]),
                                  np.array([[-1.0, 0, 0], [0, 0, 1.0], [0, 1.0, 0]]))
    world.place_shoe(0, first)
    world.place_shoe(1, second)
    checks = world.checks()
    assert checks["both_in_box"] and checks["first_z_opposite_box_y"] and checks["x_axes_opposite"]
    assert checks["both_side"]
    # a left shoe's outside is its local +Y, here pointing up; the right shoe's outside (-Y) points down
    assert left is Handedness.LEFT
    assert [s.visible_side for s in world.snapshot().shoes] == [VisibleSide.OUTSIDE, VisibleSide.INSIDE]
    assert checks["inside_outside"] is True and checks["packed"] is True
    # the second shoe turned over (180 deg about its X): it shows its outside too, and the pair is not packed
    world.place_shoe(1, ShoePose.from_matrix(np.array([box.center[0], y_c + 0.003, shoe.width / 2 + 0.003]),
                                             np.array([[-1.0, 0, 0], [0, 0, -1.0], [0, -1.0, 0]])))
    assert [s.visible_side for s in world.snapshot().shoes] == [VisibleSide.OUTSIDE, VisibleSide.OUTSIDE]
    turned = world.checks()
    assert turned["inside_outside"] is False and turned["packed"] is False and turned["both_side"] is True
    flipped = ShoePose.from_matrix(np.array(second.position), np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]]))
    world.place_shoe(1, flipped)
    assert not world.checks()["x_axes_opposite"] and not world.checks()["packed"]


def test_a_first_shoe_the_drop_moves_out_of_the_box_is_no_longer_counted_in_it(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The release simulates the first shoe as an obstacle and moves it; its in_box follows where it ends."""
    from dataclasses import replace

    from hal.sim import section as sec

    world = make_world()
    world.reset("top+side")
    box, shoe = world.box, world.shoe_model
    first = next(i for i, s in enumerate(world.snapshot().shoes) if s.state is ShoeState.SIDE)
    y_b = box.center[1] + box.size[1] / 2
    world.place_shoe(first, ShoePose.from_matrix(np.array([box.center[0], y_b - 0.003, shoe.width / 2 + 0.003]),
                                                 np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])))
    assert world.snapshot().shoes[first].in_box
    real = sec.run_episode
    thrown: list[sec.SectionPose] = []

    def first_thrown_out(*args: object, **kwargs: object) -> sec.SectionResult:
        result = real(*args, **kwargs)  # type: ignore[arg-type]
        if result.first_pose is None:  # an episode without the first shoe in it (a push while carrying)
            return result
        thrown.append(replace(result.first_pose, y=result.first_pose.y + 0.6))
        return replace(result, first_pose=thrown[-1])

    monkeypatch.setattr(sec, "run_episode", first_thrown_out)
    _drop_top_shoe_at_p_c(world, 1 - first)
    assert thrown, "the drop did not simulate the first shoe"
    assert world.snapshot().shoes[first].in_box is False
    assert world.checks()["both_in_box"] is False


def test_a_commanded_tcp_path_is_projected_into_the_section_as_the_finger_path() -> None:
    """hal.sim.world.section_finger_path: y along u, height above the table, phi = tool tilt (0 = down)."""
    from hal.sim.world import section_finger_path

    u = np.array([0.0, 1.0, 0.0])
    poses = np.repeat(np.eye(4)[None], 3, axis=0)
    poses[:, :3, :3] = np.diag([1.0, -1.0, -1.0])  # tool z straight down
    poses[:, :3, 3] = [[0.5, 0.1, 0.30], [0.5, 0.2, 0.25], [0.5, 0.2, 0.25]]
    tilt = 0.3  # the last sample tilted about world x: the tool axis leans towards +y
    c, s = np.cos(tilt), np.sin(tilt)
    poses[2, :3, 2] = [0.0, s, -c]
    path = section_finger_path(np.array([1.0, 1.5, 2.0]), poses, u, table_z=0.05)
    assert path.t.tolist() == [0.0, 0.5, 1.0]
    assert path.y.tolist() == pytest.approx([0.1, 0.2, 0.2])
    assert path.z.tolist() == pytest.approx([0.25, 0.20, 0.20])
    assert path.phi.tolist() == pytest.approx([0.0, 0.0, tilt])


def _drop_side_shoe_into_box(world: CellWorld, index: int, along_x: float) -> None:
    """Shoe ``index`` on its side, held 3 cm above the box floor ``along_x`` from the box's centre, let go."""
    box = world.box
    rotation = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # sole towards wall B
    world.place_shoe(index, ShoePose.from_matrix(np.array([box.center[0] + along_x, box.center[1] + 0.04,
                                                           world.shoe_model.width / 2 + 0.03]), rotation))
    world._held, world._shoes[index].held = index, True
    world._grip = np.eye(4)
    world._release()


def test_a_shoe_let_go_past_an_end_wall_rests_on_its_rim_not_through_it() -> None:
    """The section physics works across the box; along it the end walls hold a shoe lowered 4 cm off-centre
    (a grasp taken off the shoe's middle): that end lies on the rim, the shoe is not in the box, and it
    stands above the rim where the camera sees it."""
    world = make_world()
    world.reset("side+side-io")
    _drop_side_shoe_into_box(world, 0, 0.04)
    shoe = world.snapshot().shoes[0]
    assert any(e["event"] == "on_end_wall" for e in world.events)
    assert not shoe.in_box and not world.checks()["both_in_box"]
    assert float(world._world_hull(world._shoes[0])[:, 2].max()) > world.box.size[2] + 0.02
    centred = make_world()
    centred.reset("side+side-io")
    _drop_side_shoe_into_box(centred, 0, 0.0)
    assert centred.snapshot().shoes[0].in_box and not any(e["event"] == "on_end_wall" for e in centred.events)
