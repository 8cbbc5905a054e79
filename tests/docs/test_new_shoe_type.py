"""docs/new-shoe-type.md stays true: every command in its bash blocks runs, and a data-only type is packed
in its own box by `cell run`, `cell bench` and `cell devices --sim`.

The commands run in a temporary folder holding only what a user adding the type has: the example's data
files (docs/examples/ankle_boot) and the shipped tree library they include, so the example cannot lean
on anything else in the checkout. Timeouts are hang guards only.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from domain.catalogue import load_box, load_shoe
from domain.catalogue.loader import CATALOGUE_DIR

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
DOC = ROOT / "docs" / "new-shoe-type.md"
EXAMPLE = ROOT / "docs" / "examples" / "ankle_boot"
SHOE = EXAMPLE / "ankle_boot.yaml"
TREE = EXAMPLE / "ankle_boot_tree.yaml"
HANG_GUARD_S = 300.0
EXIT_NOTE = re.compile(r"#\s*exit\s+([0-9]+(?:\s+or\s+[0-9]+)*)\s*$")


def doc_commands() -> list[tuple[list[str], set[int], str]]:
    """(argv, allowed exit codes, line) of every command line in the doc's ```bash blocks; a trailing
    ``# exit 0 or 1`` widens the allowed codes (a run that may honestly end "NOT packed")."""
    commands = []
    for block in re.findall(r"```bash\n(.*?)```", DOC.read_text(encoding="utf-8"), flags=re.DOTALL):
        for line in block.splitlines():
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            note = EXIT_NOTE.search(line)
            allowed = {int(code) for code in re.findall(r"[0-9]+", note.group(1))} if note else {0}
            argv = shlex.split(line, comments=True)
            commands.append((argv, allowed, line))
    return commands


COMMANDS = doc_commands()


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder with the example's files where the doc has them and the shipped library the tree includes."""
    root = tmp_path_factory.mktemp("new-shoe-type")
    shutil.copytree(EXAMPLE, root / "docs" / "examples" / "ankle_boot")
    (root / "trees" / "data").mkdir(parents=True)
    shutil.copy(ROOT / "trees" / "data" / "packing.yaml", root / "trees" / "data" / "packing.yaml")
    return root


def test_the_doc_has_commands_and_names_files_that_exist() -> None:
    assert len(COMMANDS) >= 8
    assert all(argv[0] == "cell" for argv, _, _ in COMMANDS), "every command is a `cell` command"
    text = DOC.read_text(encoding="utf-8")
    for link in re.findall(r"\]\((examples/[^)]+)\)", text):
        assert (DOC.parent / link).exists(), f"docs/new-shoe-type.md links to missing {link}"
    for argv, _, line in COMMANDS:
        for arg in argv:
            if arg.startswith("docs/"):
                assert (ROOT / arg).is_file(), f"{line!r} names missing {arg}"


@pytest.mark.parametrize(("argv", "allowed", "line"), COMMANDS, ids=[line[:90] for _, _, line in COMMANDS])
def test_every_command_in_the_doc_runs(workdir: Path, argv: list[str], allowed: set[int], line: str) -> None:
    env = dict(os.environ, PATH=f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}",
               XDG_STATE_HOME=str(workdir / "state"), MPLBACKEND="Agg")
    try:
        done = subprocess.run(argv, cwd=workdir, env=env, capture_output=True, text=True, timeout=HANG_GUARD_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"hung: {line}")
    output = done.stdout + done.stderr
    assert done.returncode in allowed, f"{line}\nexit {done.returncode}, allowed {sorted(allowed)}:\n{output[-3000:]}"
    # an allowed exit 1 is a pair that did not pack, never a type the station cannot handle
    for sign in ("Traceback", "CatalogueError", "internal device error"):
        assert sign not in output, f"{line}\n{sign} in the output:\n{output[-3000:]}"
    if "--out" in argv:
        assert (workdir / argv[argv.index("--out") + 1]).is_file(), f"{line} wrote no picture"
    if argv[1] == "run":
        assert "summary:" in output or '"success"' in output, output[-2000:]


def test_cell_run_packs_a_data_only_type_in_the_box_its_file_names(capsys: pytest.CaptureFixture[str]) -> None:
    from cell.commands.run import main

    code = main(["--shoe", str(SHOE), "--tree", str(TREE), "--perception", "oracle", "--pairs", "1", "--seed",
                 "2", "--json", "--in-process", "--no-log"])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    box = load_box(EXAMPLE / "ankle_boot_box.yaml")
    assert summary["shoe"] == "ankle_boot" and summary["final"]["box"]["size"] == pytest.approx(list(box.size))
    assert code == 0 and summary["success"], summary["failure"]


def test_a_bench_trial_runs_in_the_shoe_files_default_box(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # a type whose box is not named as the type: the bench must read default_box, not reuse the type's name
    from cell.bench import suites
    from cell.station import DirectStation

    text = (CATALOGUE_DIR / "shoes" / "sports.yaml").read_text()
    assert "default_box: sports" in text
    shoe_file = tmp_path / "sports.yaml"
    shoe_file.write_text(text.replace("default_box: sports", "default_box: leather"))
    boxes: list[str] = []
    create = DirectStation.create.__func__  # type: ignore[attr-defined]

    def recording_create(cls: type[DirectStation], shoe: str, box: str, *args: Any, **kwargs: Any) -> DirectStation:
        boxes.append(box)
        return create(cls, shoe, box, *args, **kwargs)  # type: ignore[no-any-return]

    monkeypatch.setattr(DirectStation, "create", classmethod(recording_create))
    summary = suites.pack_trial({"suite": "packing", "shoe": str(shoe_file), "combo": "side+side-io",
                                 "mode": "closed_loop", "contact": True, "seed": 0, "perception": "oracle"})
    assert boxes == ["leather"] and "success" in summary


def test_cell_devices_sim_builds_the_world_in_the_shoe_files_default_box() -> None:
    from cell.commands.devices import _host

    args = argparse.Namespace(world="cell", shoe=str(SHOE), box=None, seed=0, time_scale=math.inf, state_rate=500.0,
                              watchdog_s=None, combo=None)
    cell = _host(args, None)
    try:
        assert cell.world.shoe_model.name == "ankle_boot"  # type: ignore[union-attr]
        assert cell.world.box_model.name == load_box(load_shoe(SHOE).default_box).name == "ankle_boot_box"  # type: ignore[union-attr]
    finally:
        cell.close()
