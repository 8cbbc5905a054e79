"""`cell replay run.mcap`: the recorded frames perceived again, and where perception now decides differently."""

from __future__ import annotations

import contextlib
import io
import json
from collections.abc import Callable, Iterator
from pathlib import Path

import foxglove
import numpy as np
import pytest
import torch
from foxglove.channels import CompressedImageChannel
from foxglove.messages import CompressedImage
from numpy.typing import NDArray

from behaviours.world_model import PackParams
from cell.cli import main
from cell.tools import recording as rec
from cell.tools.replay import RecordedFrame, compare
from domain.perceived import PerceivedShoe, Perception
from domain.scene import ShoeState, VisibleSide
from hal.messages import CameraIntrinsics, RgbdFrame
from perception.network import KeypointNet, save_weights

Perceived = Callable[[ShoeState, VisibleSide | None, float, float], PerceivedShoe]


def run_cli(*argv: str) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        rc = main(list(argv))
    return rc, out.getvalue(), err.getvalue()


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A pair packed through the camera (KeypointNet, the default), recorded as MCAP."""
    path = tmp_path_factory.mktemp("replay") / "run.mcap"
    rc, _, err = run_cli("run", "--seed", "2", "--record", str(path), "--no-log")
    assert rc == 0, err
    yield path


def recorded_perceptions(path: Path) -> int:
    from mcap.reader import make_reader

    with path.open("rb") as stream:
        return sum(1 for _ in make_reader(stream).iter_messages(topics=[rec.PERCEPTION_RESULT]))


@pytest.mark.slow
def test_the_weights_that_recorded_agree_everywhere(recording: Path) -> None:
    rc, out, err = run_cli("replay", str(recording), "--json")
    report = json.loads(out)
    assert rc == 0, err
    assert report["agrees"] and report["differing"] == 0
    assert report["perceptions"] == recorded_perceptions(recording) == len(report["frames"])
    assert all(f["recorded"]["next_step"] == f["replayed"]["next_step"] for f in report["frames"])
    assert all(f["keypoint_max_mm"] is not None and f["keypoint_max_mm"] <= 5.0 for f in report["frames"]
               if f["recorded"]["table"] or f["recorded"]["box"])
    assert "agrees with the recording on all" in err


@pytest.mark.slow
def test_other_weights_are_reported_step_by_step_where_they_differ(recording: Path, tmp_path: Path) -> None:
    torch.manual_seed(0)
    untrained = tmp_path / "untrained.pt"
    save_weights(KeypointNet(), untrained)  # a network that has learnt nothing: it cannot find a keypoint
    rc, out, _ = run_cli("replay", str(recording), "--weights", str(untrained))
    assert rc == 1
    assert "DIFFERS" in out and "next step" in out and "not found now" in out
    rc, out, _ = run_cli("replay", str(recording), "--weights", str(untrained), "--json")
    report = json.loads(out)
    assert rc == 1 and not report["agrees"] and report["differing"] >= 1
    first = report["frames"][0]
    assert not first["agrees"] and first["recorded"]["next_step"] != first["replayed"]["next_step"]


@pytest.mark.slow
def test_perturbed_weights_move_keypoints_and_say_by_how_much(recording: Path, tmp_path: Path) -> None:
    """The check of new weights: a small change to the shipped network shows as keypoint distances."""
    from perception.network import load_weights
    from perception.pipeline import SHIPPED_WEIGHTS

    net = load_weights(SHIPPED_WEIGHTS)
    torch.manual_seed(1)
    with torch.no_grad():
        for parameter in net.parameters():
            parameter.add_(torch.randn_like(parameter) * 0.05 * parameter.std().clamp(min=1e-3))
    perturbed = tmp_path / "perturbed.pt"
    save_weights(net, perturbed, extra=net.extra)
    rc, out, _ = run_cli("replay", str(recording), "--weights", str(perturbed), "--tolerance-mm", "0", "--json")
    report = json.loads(out)
    moved = [f["keypoint_max_mm"] for f in report["frames"] if f["keypoint_max_mm"] is not None]
    assert moved and max(moved) > 0.0  # the keypoints moved...
    assert rc == 1 and any("mm from the recorded one" in d for f in report["frames"] for d in f["differences"])
    rc, out, _ = run_cli("replay", str(recording), "--weights", str(perturbed), "--tolerance-mm", "1000", "--json")
    # ...and with a tolerance above any move, only a changed state, count or decision is a difference
    assert all("mm from the recorded one" not in d for f in json.loads(out)["frames"] for d in f["differences"])


# ------------------------------------------------------------------------------ bad input


def test_a_missing_recording_is_bad_input(tmp_path: Path) -> None:
    rc, _, err = run_cli("replay", str(tmp_path / "nowhere.mcap"))
    assert rc == 2 and "nowhere.mcap: no such file" in err


def test_a_file_that_is_not_an_mcap_is_bad_input(tmp_path: Path) -> None:
    path = tmp_path / "notes.mcap"
    path.write_text("not a recording\n")
    rc, _, err = run_cli("replay", str(path))
    assert rc == 2 and "not an MCAP file" in err


def test_an_mcap_without_the_topics_a_replay_needs_is_bad_input(tmp_path: Path) -> None:
    path = tmp_path / "images-only.mcap"
    context = foxglove.Context()
    with foxglove.open_mcap(path, context=context):
        CompressedImageChannel(rec.CAMERA_IMAGE, context=context).log(CompressedImage(data=b"", format="png"))
    rc, _, err = run_cli("replay", str(path))
    assert rc == 2 and "has no" in err
    missing = err.split("has no", 1)[1].split("(", 1)[0]  # the topics it names as missing
    assert rec.CAMERA_DEPTH in missing and rec.PERCEPTION_RESULT in missing and rec.CAMERA_IMAGE not in missing


def test_missing_weights_are_bad_input(tmp_path: Path) -> None:
    rc, _, err = run_cli("replay", str(tmp_path / "run.mcap"), "--weights", str(tmp_path / "none.pt"))
    assert rc == 2 and "none.pt: no such file" in err


# ------------------------------------------------------------------------------ the comparison


def frame_of(perception: Perception, params: PackParams) -> RecordedFrame:
    k = CameraIntrinsics(4, 4, 1.0, 1.0, 2.0, 2.0)
    rgbd = RgbdFrame(np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), np.uint16), k)
    return RecordedFrame(1, 1, 0, rgbd, np.eye(4), perception, params)


def moved(shoe: PerceivedShoe, keypoint: int, by_m: float) -> PerceivedShoe:
    keypoints: NDArray[np.float64] = shoe.keypoints.copy()
    keypoints[keypoint, 0] += by_m
    return PerceivedShoe(keypoints, shoe.visible, shoe.confidence, shoe.state, shoe.visible_side, shoe.position,
                         shoe.yaw, shoe.width, shoe.height, shoe.length)


def test_the_same_perception_agrees(perceived: Perceived, pack_params: Callable[..., PackParams]) -> None:
    shoes = (perceived(ShoeState.BOTTOM, None, 0.5, -0.2), perceived(ShoeState.SIDE, VisibleSide.INSIDE, 0.4, -0.05))
    result = compare(frame_of(Perception(shoes), pack_params()), Perception(shoes))
    assert result.agrees and result.keypoint_max_mm == 0.0


def test_a_changed_state_and_the_decision_it_changes_are_named(
        perceived: Perceived, pack_params: Callable[..., PackParams]) -> None:
    was = (perceived(ShoeState.BOTTOM, None, 0.5, -0.2), perceived(ShoeState.SIDE, VisibleSide.INSIDE, 0.4, -0.05))
    now = (perceived(ShoeState.SIDE, VisibleSide.OUTSIDE, 0.5, -0.2), was[1])
    result = compare(frame_of(Perception(was), pack_params()), Perception(now))
    assert not result.agrees
    assert any("bottom on the table in the recording, side-outside on the table now" in d for d in result.differences)
    assert any(d.startswith("next step push(") and "place_first(" in d for d in result.differences)


def test_a_lost_shoe_and_moved_keypoints_are_named(perceived: Perceived,
                                                    pack_params: Callable[..., PackParams]) -> None:
    was = (perceived(ShoeState.SIDE, VisibleSide.OUTSIDE, 0.5, -0.2),
           perceived(ShoeState.SIDE, VisibleSide.INSIDE, 0.4, -0.05))
    lost = compare(frame_of(Perception(was), pack_params()), Perception(was[:1]))
    assert any("detected 2 on the table" in d for d in lost.differences)
    assert any("side-inside shoe at (0.400, -0.050) m of the recording is not found now" in d
               for d in lost.differences)
    shifted = compare(frame_of(Perception(was), pack_params()), Perception((moved(was[0], 1, 0.012), was[1])),
                      tolerance_mm=5.0)
    assert shifted.keypoint_max_mm == pytest.approx(12.0)
    assert shifted.differences == ("the shoe at (0.500, -0.200) m: its heel keypoint is 12.0 mm from the recorded "
                                   "one (tolerance 5 mm)",)
    within = compare(frame_of(Perception(was), pack_params()), Perception((moved(was[0], 1, 0.003), was[1])),
                     tolerance_mm=5.0)
    assert within.agrees and within.keypoint_max_mm == pytest.approx(3.0)
