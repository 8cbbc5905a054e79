"""The fake UR controller against the real ur_rtde 1.6.5 clients: receive, IO, control and dashboard.

Every ur_rtde client runs in a child process (``run_client``): a constructor facing a port that accepts and
never answers blocks forever holding the GIL, and a native crash must not take pytest with it. Timeouts are
hang guards only; nothing here asserts on wall-clock durations.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from typing import Any

import pytest

from tests.hal.drivers.fake_ur import INITIAL_Q
from tests.hal.drivers.fake_ur_fixture import REPO, FakeUR, FakeURError, FakeURFactory, HostLock, require_ur_rtde
from tests.waiting import wait_until

CLIENT_TIMEOUT_S = 60.0
_PRELUDE = '''
import json, socket, sys, time
HOST, CONTROL_PORT = sys.argv[1], int(sys.argv[2])

def control(request):
    with socket.create_connection((HOST, CONTROL_PORT), timeout=10) as sock:
        sock.sendall(json.dumps(request).encode() + b"\\n")
        return json.loads(sock.makefile().readline())

def wait_until(predicate, what, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise TimeoutError(what)
        time.sleep(0.002)

def refusal(call):
    try:
        call()
    except Exception as exc:
        return str(exc)
    return None

def report(**values):
    print("RESULT " + json.dumps(values), flush=True)
'''


def run_client(fake: FakeUR, body: str, timeout: float = CLIENT_TIMEOUT_S) -> dict[str, Any]:
    """Run ``body`` (Python using ur_rtde, HOST, control(), wait_until(), report()) in a child process; its report."""
    require_ur_rtde()
    script = _PRELUDE + textwrap.dedent(body)
    done = subprocess.run([sys.executable, "-c", script, fake.host, str(fake.control_port)], cwd=REPO,
                          capture_output=True, text=True, timeout=timeout)
    assert done.returncode == 0, f"client exited {done.returncode}\nstdout:\n{done.stdout}\nstderr:\n{done.stderr}"
    results = [line for line in done.stdout.splitlines() if line.startswith("RESULT ")]
    assert results, f"client reported nothing\nstdout:\n{done.stdout}\nstderr:\n{done.stderr}"
    report: dict[str, Any] = json.loads(results[-1].removeprefix("RESULT "))
    return report


def test_receive_interface_reads_the_initial_state(fake_ur: FakeUR) -> None:
    got = run_client(fake_ur, """
        import rtde_receive
        r = rtde_receive.RTDEReceiveInterface(HOST)
        report(q=r.getActualQ(), robot_mode=r.getRobotMode(), safety_mode=r.getSafetyMode(),
               safety_bits=r.getSafetyStatusBits(), output_bits=r.getActualDigitalOutputBits(),
               runtime_state=r.getRuntimeState(), status_bits=r.getRobotStatus(), pose=r.getActualTCPPose(),
               joint_modes=r.getJointMode())
        r.disconnect()
    """)
    assert got["q"] == pytest.approx(list(INITIAL_Q))
    assert (got["robot_mode"], got["safety_mode"], got["safety_bits"]) == (7, 1, 1)
    assert (got["output_bits"], got["runtime_state"], got["status_bits"]) == (0, 1, 1)
    assert got["pose"] == pytest.approx([-0.4922, -0.1334, 0.4878, 2.2206, 2.2206, 0.0], abs=1e-3)
    assert got["joint_modes"] == [253] * 6
    assert fake_ur.status()["connections_total"]["30004"] == 1


def test_io_interface_sets_outputs_beside_the_control_interface_and_the_receive_interface_reads_them(
        fake_ur: FakeUR) -> None:
    got = run_client(fake_ur, """
        import rtde_control, rtde_io, rtde_receive
        io = rtde_io.RTDEIOInterface(HOST)
        c = rtde_control.RTDEControlInterface(HOST)
        r = rtde_receive.RTDEReceiveInterface(HOST)
        sent = [io.setStandardDigitalOut(2, True), io.setStandardDigitalOut(5, True),
                io.setStandardDigitalOut(5, False), io.setToolDigitalOut(1, True),
                io.setAnalogOutputVoltage(0, 0.5), io.setAnalogOutputCurrent(1, 0.25), io.setSpeedSlider(0.3)]
        wait_until(lambda: r.getTargetSpeedFraction() == 0.3, "the speed slider to arrive")
        report(sent=sent, bits=r.getActualDigitalOutputBits(), out2=r.getDigitalOutState(2),
               out5=r.getDigitalOutState(5), tool1=r.getDigitalOutState(17), analog0=r.getStandardAnalogOutput0(),
               analog1=r.getStandardAnalogOutput1(), control_running=c.isProgramRunning(),
               second_control=refusal(lambda: rtde_control.RTDEControlInterface(HOST)))
        io.disconnect()
        c.disconnect()
        r.disconnect()
    """)
    assert all(got["sent"]) and got["control_running"]
    assert "already in use" in got["second_control"]
    assert got["bits"] == 1 << 2 | 1 << 17
    assert (got["out2"], got["out5"], got["tool1"]) == (True, False, True)
    assert (got["analog0"], got["analog1"]) == pytest.approx((5.0, 0.008))
    status = fake_ur.status()
    assert status["digital_output_bits"] == 1 << 2 | 1 << 17
    assert status["analog_outputs"] == pytest.approx([5.0, 0.008])
    assert status["analog_output_domains"] == ["voltage", "current"]
    assert status["speed_fraction"] == pytest.approx(0.3)


def test_control_interface_uploads_its_script_and_servoj_at_500_hz_moves_the_arm(fake_ur: FakeUR) -> None:
    got = run_client(fake_ur, """
        import rtde_control, rtde_receive
        c = rtde_control.RTDEControlInterface(HOST)
        r = rtde_receive.RTDEReceiveInterface(HOST)
        running = c.isProgramRunning()
        target = list(r.getActualQ())
        target[0] += 0.6
        target[5] -= 0.3
        steps, max_qd = 0, 0.0
        deadline = time.monotonic() + 20
        while max(abs(a - b) for a, b in zip(r.getActualQ(), target)) > 1e-9:
            cycle = c.initPeriod()
            c.servoJ(target, 0.5, 0.5, 0.002, 0.1, 300)
            steps += 1
            max_qd = max(max_qd, *(abs(v) for v in r.getActualQd()))
            c.waitPeriod(cycle)
            if time.monotonic() > deadline:
                raise TimeoutError("the arm to reach the servo target")
        stopped = c.servoStop()
        report(running=running, status=c.getRobotStatus(), target=target, steps=steps, max_qd=max_qd,
               stopped=stopped)
        c.stopScript()
        c.disconnect()
        r.disconnect()
    """)
    assert got["running"] and got["status"] == 3 and got["stopped"]
    assert 3.0 < got["max_qd"] <= 3.14 + 1e-9
    status = fake_ur.status()
    assert status["q"] == pytest.approx(got["target"], abs=1e-9)
    assert status["qd"] == [0.0] * 6
    assert status["commands"] == {"servoJ": got["steps"], "servoStop": 1, "stopScript": 1}
    assert status["scripts"] == {"count": 1, "last_first_line": "def rtde_control():"}
    assert not status["program_running"]


def test_movej_blocks_until_the_arm_arrives_and_stopj_halts_an_async_movej(fake_ur: FakeUR) -> None:
    got = run_client(fake_ur, """
        import rtde_control
        c = rtde_control.RTDEControlInterface(HOST)
        q1 = list(control({"cmd": "status"})["q"])
        q1[0] += 0.3
        q1[1] -= 0.2
        blocking = c.moveJ(q1, 1.5, 1.4)
        arrived = control({"cmd": "status"})["q"]
        far = list(q1)
        far[0] -= 1.0
        started = c.moveJ(far, 0.1, 1.4, True)
        running_async = c.getAsyncOperationProgressEx().isAsyncOperationRunning()
        wait_until(lambda: control({"cmd": "status"})["q"][0] < q1[0] - 0.01, "the async move to start")
        c.stopJ(2.0)
        halted = control({"cmd": "status"})
        wait_until(lambda: not c.getAsyncOperationProgressEx().isAsyncOperationRunning(), "the async op to end")
        time.sleep(0.05)
        later = control({"cmd": "status"})["q"]
        report(blocking=blocking, q1=q1, arrived=arrived, started=started, running_async=running_async,
               far=far, halted_q=halted["q"], halted_qd=halted["qd"], later=later)
        c.disconnect()
    """)
    assert got["blocking"] and got["arrived"] == pytest.approx(got["q1"], abs=1e-9)
    assert got["started"] and got["running_async"]
    assert got["far"][0] < got["halted_q"][0] < got["q1"][0]
    assert got["halted_qd"] == [0.0] * 6 and got["later"] == got["halted_q"]
    assert fake_ur.status()["commands"] == {"moveJ": 2, "stopJ": 1}


def test_protective_stop_shows_in_the_safety_bits_fails_commands_and_the_dashboard_unlocks_it(fake_ur: FakeUR) -> None:
    got = run_client(fake_ur, """
        import dashboard_client, rtde_control, rtde_receive
        c = rtde_control.RTDEControlInterface(HOST)
        r = rtde_receive.RTDEReceiveInterface(HOST)
        d = dashboard_client.DashboardClient(HOST)
        d.connect()
        q = r.getActualQ()
        unlock_when_normal = refusal(d.unlockProtectiveStop)
        control({"cmd": "protective_stop"})
        wait_until(r.isProtectiveStopped, "the protective stop to show")
        wait_until(lambda: not c.isProgramRunning(), "the program to stop")
        stopped = dict(bits=r.getSafetyStatusBits(), mode=r.getSafetyMode(), text=d.safetystatus(),
                       move=c.moveJ(q), robot_mode=r.getRobotMode())
        d.unlockProtectiveStop()
        wait_until(lambda: r.getSafetyStatusBits() == 1, "the unlock to show")
        reuploaded = c.reuploadScript()
        wait_until(c.isProgramRunning, "the re-uploaded program to run")
        move_after = c.moveJ(q)
        triggered = c.triggerProtectiveStop()
        wait_until(r.isProtectiveStopped, "the triggered protective stop to show")
        report(unlock_when_normal=unlock_when_normal, stopped=stopped, reuploaded=reuploaded,
               move_after=move_after, triggered=triggered, mode_after_trigger=r.getSafetyMode())
        c.disconnect()
        r.disconnect()
        d.disconnect()
    """)
    assert "not protective stopped" in got["unlock_when_normal"]
    assert got["stopped"] == {"bits": 1 << 2 | 1 << 10, "mode": 3, "text": "Safetystatus: PROTECTIVE_STOP",
                              "move": False, "robot_mode": 7}
    assert got["reuploaded"] and got["move_after"]
    assert not got["triggered"] and got["mode_after_trigger"] == 3
    status = fake_ur.status()
    assert status["scripts"]["count"] == 2 and not status["program_running"]
    assert status["commands"] == {"moveJ": 1, "triggerProtectiveStop": 1}


def test_a_watchdog_that_is_not_kicked_stops_the_program(fake_ur: FakeUR) -> None:
    got = run_client(fake_ur, """
        import rtde_control
        c = rtde_control.RTDEControlInterface(HOST)
        armed = c.setWatchdog(1.0)
        kicks = []
        for _ in range(10):
            kicks.append(c.kickWatchdog())
            time.sleep(0.05)
        running_while_kicked = c.isProgramRunning()
        wait_until(lambda: not c.isProgramRunning(), "the watchdog to stop the program")
        report(armed=armed, kicks=kicks, running_while_kicked=running_while_kicked,
               move=c.moveJ(control({"cmd": "status"})["q"]))
        c.disconnect()
    """)
    assert got["armed"] and all(got["kicks"]) and got["running_while_kicked"]
    assert not got["move"]
    status = fake_ur.status()
    assert status["watchdog_fired"] and not status["program_running"] and not status["watchdog_armed"]
    assert "watchdog" in status["program_error"]


def test_upper_range_registers_work_and_programs_on_30002_run_beside_or_replace_the_control_script(
        fake_ur: FakeUR) -> None:
    got = run_client(fake_ur, """
        import rtde_control, script_client
        flags = rtde_control.RTDEControlInterface.FLAG_UPLOAD_SCRIPT
        flags |= rtde_control.RTDEControlInterface.FLAG_UPPER_RANGE_REGISTERS
        c = rtde_control.RTDEControlInterface(HOST, 500.0, flags)
        q = list(control({"cmd": "status"})["q"])
        q[2] += 0.1
        moved = c.moveJ(q, 1.0, 1.0)
        s = script_client.ScriptClient(HOST, 5, 15, 30002)
        s.connect()
        s.sendScriptCommand("sec blink():\\n  set_standard_digital_out(1, True)\\nend\\n")
        wait_until(lambda: control({"cmd": "status"})["scripts"]["count"] == 2, "the sec program to arrive")
        beside = c.isProgramRunning()
        s.sendScriptCommand('popup("hello")\\n')
        wait_until(lambda: not c.isProgramRunning(), "the one-line program to replace the control script")
        report(moved=moved, q=q, beside=beside)
        s.disconnect()
        c.disconnect()
    """)
    assert got["moved"] and got["beside"]
    status = fake_ur.status()
    assert status["q"] == pytest.approx(got["q"], abs=1e-9)
    assert status["commands"] == {"moveJ": 1}
    assert status["scripts"] == {"count": 3, "last_first_line": 'popup("hello")'}
    assert status["program"] == "<unnamed>" and status["connections_total"]["30002"] == 1


def test_dashboard_answers_serial_state_power_and_unknown_commands(fake_ur_factory: FakeURFactory) -> None:
    fake = fake_ur_factory("--serial", "20235500042")
    got = run_client(fake, """
        import dashboard_client
        d = dashboard_client.DashboardClient(HOST)
        d.connect()
        answers = dict(serial=d.getSerialNumber(), model=d.getRobotModel(), mode=d.robotmode(),
                       safety=d.safetystatus(), remote=d.isInRemoteControl(), version=d.polyscopeVersion(),
                       running=d.running(), state=d.programState())
        d.send("make coffee\\n")
        answers["unknown"] = d.receive()
        d.powerOff()
        answers["off"] = d.robotmode()
        d.powerOn()
        answers["on"] = d.robotmode()
        d.brakeRelease()
        answers["released"] = d.robotmode()
        report(**answers)
        d.disconnect()
    """)
    assert got == {"serial": "20235500042", "model": "UR5", "mode": "Robotmode: RUNNING",
                   "safety": "Safetystatus: NORMAL", "remote": True, "version": "5.15.0.11013", "running": False,
                   "state": "STOPPED <unnamed>", "unknown": "could not understand: 'make coffee'",
                   "off": "Robotmode: POWER_OFF", "on": "Robotmode: IDLE", "released": "Robotmode: RUNNING"}


def test_emergency_stop_powers_the_arm_off_until_released_and_powered_on_again(fake_ur: FakeUR) -> None:
    got = run_client(fake_ur, """
        import dashboard_client, rtde_receive
        r = rtde_receive.RTDEReceiveInterface(HOST)
        d = dashboard_client.DashboardClient(HOST)
        d.connect()
        control({"cmd": "emergency_stop", "pressed": True})
        wait_until(r.isEmergencyStopped, "the emergency stop to show")
        pressed = dict(mode=r.getSafetyMode(), bits=r.getSafetyStatusBits(), robot_mode=r.getRobotMode(),
                       unlock=refusal(d.unlockProtectiveStop))
        d.powerOn()
        pressed["robot_mode_after_power_on"] = r.getRobotMode()
        control({"cmd": "emergency_stop", "pressed": False})
        wait_until(lambda: r.getSafetyMode() == 1, "the release to show")
        released = dict(bits=r.getSafetyStatusBits(), robot_mode=r.getRobotMode())
        d.powerOn()
        d.brakeRelease()
        wait_until(lambda: r.getRobotMode() == 7, "the arm to run again")
        report(pressed=pressed, released=released)
        r.disconnect()
        d.disconnect()
    """)
    assert got["pressed"]["mode"] == 7 and got["pressed"]["bits"] == 1 << 6 | 1 << 7 | 1 << 10
    assert got["pressed"]["robot_mode"] == 3 and got["pressed"]["robot_mode_after_power_on"] == 3
    assert "emergency stop is pressed" in got["pressed"]["unlock"]
    assert got["released"] == {"bits": 1, "robot_mode": 3}


def test_the_set_wrench_is_the_tcp_force_and_drop_clients_cuts_every_connection(fake_ur: FakeUR) -> None:
    got = run_client(fake_ur, """
        import dashboard_client, rtde_receive
        r = rtde_receive.RTDEReceiveInterface(HOST)
        d = dashboard_client.DashboardClient(HOST)
        d.connect()
        control({"cmd": "set_wrench", "wrench": [1, 2, 3, 0.1, 0.2, 0.3]})
        wait_until(lambda: r.getActualTCPForce()[0] == 1.0, "the wrench to show")
        force, raw = r.getActualTCPForce(), r.getFtRawWrench()
        before = control({"cmd": "status"})["clients"]
        control({"cmd": "drop_clients"})
        wait_until(lambda: not r.isConnected(), "the receive interface to notice")
        report(force=force, raw=raw, before=before, dashboard_after=refusal(d.robotmode))
    """)
    assert got["force"] == got["raw"] == [1.0, 2.0, 3.0, 0.1, 0.2, 0.3]
    assert got["before"]["30004"] == 1 and got["before"]["29999"] == 1
    assert got["dashboard_after"] is not None
    assert fake_ur.status()["clients"] == {"30004": 0, "29999": 0, "30001": 0, "30002": 0, "30003": 0}


def test_a_muted_fake_accepts_and_never_answers_so_a_constructor_hangs(fake_ur_factory: FakeURFactory) -> None:
    require_ur_rtde()
    fake = fake_ur_factory("--mute")
    construct = "import rtde_receive, sys; rtde_receive.RTDEReceiveInterface(sys.argv[1])"
    child = subprocess.Popen([sys.executable, "-c", construct, fake.host], cwd=REPO,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_until(lambda: fake.status()["connections_total"].get("30004", 0) >= 1, "the child connects",
                   CLIENT_TIMEOUT_S)
        with pytest.raises(subprocess.TimeoutExpired):
            child.wait(timeout=2.0)  # connected, and the constructor does not return
    finally:
        child.kill()
        child.wait()
    assert fake.status()["muted"]
    fake.mute(False)
    got = run_client(fake, """
        import rtde_receive
        r = rtde_receive.RTDEReceiveInterface(HOST)
        report(mode=r.getRobotMode())
        r.disconnect()
    """)
    assert got["mode"] == 7


def test_the_fake_stops_on_sigterm_with_status_0_and_a_killed_fake_frees_its_address(
        fake_ur_factory: FakeURFactory) -> None:
    first = fake_ur_factory()
    first.kill()
    assert first.process.returncode == -9
    second = fake_ur_factory()
    assert second.status()["ok"]
    assert second.stop() == 0


def test_control_requests_that_the_fake_cannot_do_are_refused(fake_ur: FakeUR) -> None:
    assert fake_ur.control({"cmd": "levitate"}) == {
        "ok": False, "error": "ValueError: unknown cmd 'levitate': status, protective_stop, emergency_stop, "
                              "set_wrench, drop_clients, mute"}
    with pytest.raises(FakeURError, match="6 numbers"):
        fake_ur.set_wrench([1.0, 2.0])


def test_a_second_fake_on_an_address_waits_for_the_lock_and_one_process_cannot_hold_it_twice() -> None:
    name = f"lock-test-{os.getpid()}"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from tests.hal.drivers.fake_ur_fixture import HostLock; "
         "HostLock(sys.argv[1]).acquire(10); print('held', flush=True); time.sleep(60)", name],
        cwd=REPO, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        with pytest.raises(FakeURError, match="another process has held"):
            HostLock(name).acquire(timeout=0.3)
    finally:
        holder.kill()
        holder.wait()
    lock = HostLock(name)
    lock.acquire(timeout=10)
    try:
        with pytest.raises(FakeURError, match="already runs a fake"):
            HostLock(name).acquire(timeout=10)
    finally:
        lock.release()
        lock.path.unlink()


@pytest.mark.parametrize("host", ["192.168.1.10", "localhost"])
def test_the_fake_refuses_to_bind_outside_the_loopback_network(host: str) -> None:
    done = subprocess.run([sys.executable, "-m", "tests.hal.drivers.fake_ur", "--host", host], cwd=REPO,
                          capture_output=True, text=True, timeout=30)
    assert done.returncode == 2
    assert "loopback" in done.stderr or "not an IP address" in done.stderr
