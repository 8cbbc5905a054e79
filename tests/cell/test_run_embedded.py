"""`cell run` on the embedded default (simulated cell served on loopback zenoh, reached through the clients)."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

from cell.cli import main
from cell.station import shipped_weights

if TYPE_CHECKING:
    from collections.abc import Callable

pytestmark = pytest.mark.slow


def test_side_side_io_pairs_pack_over_zenoh_and_print_one_json_object_each(
        capsys: pytest.CaptureFixture[str], assert_design_layout: Callable[[dict[str, Any]], None]) -> None:
    assert main(["run", "--shoe", "sports", "--combo", "side+side-io", "--seed", "3", "--pairs", "2", "--json",
                 "--perception", "oracle"]) == 0
    captured = capsys.readouterr()
    lines = captured.out.splitlines()
    assert len(lines) == 2
    for line, seed in zip(lines, (3, 4), strict=True):
        summary = json.loads(line)
        assert_design_layout(summary)
        assert summary["success"] is True and summary["failure"] is None and summary["seed"] == seed
        assert (summary["combo"], summary["shoe"], summary["toppling_count"]) == ("side+side-io", "sports", 0)
        assert [s["skill"] for s in summary["steps"]] == ["place_first", "place_second"]
        assert summary["final"]["checks"]["packed"] is True
    assert "over zenoh" in captured.err and "summary: 2/2 pairs packed" in captured.err


def test_a_person_sees_each_stage_and_step_and_a_summary(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--combo", "side+bottom", "--seed", "1", "--perception", "oracle"]) == 0
    out = capsys.readouterr().out
    assert "embedded simulated station" in out and "perception oracle" in out
    assert "pre-placement  push" in out and "placement      place_first" in out and "=> packed" in out
    assert "summary: 1/1 pairs packed" in out


def test_record_writes_frames_with_keypoints_tree_snapshots_and_the_summary(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--combo", "side+side-io", "--seed", "3", "--record", str(tmp_path), "--json",
                 "--perception", "oracle"]) == 0
    assert f"recorded 1 pair(s) in {tmp_path}/pair-NNN/" in capsys.readouterr().err  # a person learns where
    pair = tmp_path / "pair-000"
    frames = sorted(pair.glob("perceive-*.png"))
    trees = sorted(pair.glob("tree-*.txt"))
    assert len(frames) >= 3 and len(trees) == 2  # perceive before each step and once packed; a tree per step
    assert "place_first" in trees[0].read_text() and json.loads((pair / "summary.json").read_text())["success"]
    import cv2

    image = cv2.imread(str(frames[0]))
    assert image.shape == (480, 640, 3)


def test_by_default_keypointnet_drives_a_pair_through_the_camera(
        capsys: pytest.CaptureFixture[str], assert_design_layout: Callable[[dict[str, Any]], None]) -> None:
    """The default is the camera pipeline: capture over zenoh -> KeypointNet -> tree, end to end: this seeded
    pair packs (how often the camera packs in general is the bench's number, `cell bench packing
    --perception keypointnet`), and the note about oracle perception is not shown."""
    assert shipped_weights() is not None
    rc = main(["run", "--combo", "side+side-io", "--seed", "3", "--json"])
    captured = capsys.readouterr()
    summary = json.loads(captured.out.splitlines()[0])
    assert_design_layout(summary)
    assert "perception keypointnet" in captured.err and "ground-truth keypoints" not in captured.err
    assert rc == 0 and summary["success"] and summary["failure"] is None  # this pair packs through the camera
    assert summary["final"]["checks"]["packed"] and [s["skill"] for s in summary["steps"]] == \
        ["place_first", "place_second"]


def test_oracle_perception_says_what_it_is(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--combo", "side+side-io", "--seed", "3", "--perception", "oracle", "--in-process"]) == 0
    assert "perception oracle" in (out := capsys.readouterr().out) and "ground-truth keypoints" in out


def test_bad_input_is_rejected_before_anything_moves(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--tree", "clogs"]) == 2
    assert "no tree named 'clogs'" in capsys.readouterr().err
    assert main(["run", "--pairs", "0"]) == 2
    assert main(["run", "--config", "/nonexistent/station.toml"]) == 2
    assert "does not exist" in capsys.readouterr().err
    assert main(["run", "--control", "tcp/0.0.0.0:7448"]) == 2
    assert "not a loopback endpoint" in capsys.readouterr().err
    assert main(["run", "--weights", "/nonexistent/kp.pt", "--perception", "keypointnet"]) == 2
    assert "--weights '/nonexistent/kp.pt' does not exist" in capsys.readouterr().err
    assert main(["run", "--in-process", "--config", "x.toml"]) == 2


def test_unusable_weights_are_named_and_the_station_shuts_down_quietly(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "weights.pt"
    bad.write_bytes(b"\x00 not a weights file")
    assert main(["run", "--weights", str(bad), "--combo", "side+side-io"]) == 2
    err = capsys.readouterr().err
    assert f"cell run: {bad}: not a readable KeypointNet weights file" in err
    assert "Traceback" not in err and "tick failed" not in err  # the servers stopped before the devices closed


def test_without_a_seed_a_run_draws_one_prints_it_and_that_seed_repeats_the_run(
        capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["run", "--combo", "random", "--perception", "oracle", "--in-process", "--json", "--no-log"]
    main(argv)
    first = capsys.readouterr()
    drawn = re.search(r"cell run: seed (\d+) \(drawn; --seed \1 repeats this run\)", first.err)
    assert drawn is not None, first.err
    summary = json.loads(first.out.splitlines()[0])
    assert summary["seed"] == int(drawn.group(1))
    main([*argv, "--seed", drawn.group(1)])
    again = json.loads(capsys.readouterr().out.splitlines()[0])
    assert (again["combo"], [s["skill"] for s in again["steps"]]) == (summary["combo"],
                                                                      [s["skill"] for s in summary["steps"]])
