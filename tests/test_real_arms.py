"""The real bridge's arm path against the stand-in (ur_rtde's names and signatures; no hardware, no ur_rtde):
the speedJ stream's rate and holding, the watchdog, the limits, the start check (dom_tasks.real)."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pytest

from dom_tasks.real.arms import ArmsOptions, DualArm, StartRefused
from dom_tasks.real.clock import VirtualClock, WallClock
from dom_tasks.real.extra import MissingRealExtra, import_real
from dom_tasks.real.kinematics import CLAMP_TCP_OFFSET, UR3_DH_A, UR3_DH_ALPHA, UR3_DH_D, tcp_position
from dom_tasks.real.limits import ArmLimits, limit_command
from dom_tasks.real.standin import CB_STEP_TIME, E_SERIES_STEP_TIME, StandInArm, StandInCell
from dom_tasks.real.streamer import StreamOptions, StreamStopped

READY = np.array([-0.326785, -1.176745, 1.950187, -2.344239, -1.570796, -1.897582])
START = np.concatenate([READY, READY])
HOSTS = ("10.0.0.1", "10.0.0.2")


def make_arms(clock=None, step_times=(CB_STEP_TIME, CB_STEP_TIME), q=(READY, READY), **options):
    clock = VirtualClock() if clock is None else clock
    stand_ins = [StandInArm(q0, clock=clock, step_time=step) for q0, step in zip(q, step_times, strict=True)]
    arms = DualArm(StandInCell(dict(zip(HOSTS, stand_ins, strict=True))).interfaces(),
                   ArmsOptions(hosts=HOSTS, **options), clock=clock)
    return arms, stand_ins


def speedj_times(arm: StandInArm) -> np.ndarray:
    return np.array([call.t for call in arm.calls if call.name == "speedJ"])


def stops(arm: StandInArm) -> list:
    return [call for call in arm.calls if call.name == "speedStop"]


@pytest.mark.parametrize(("step_time", "cycles"), [(CB_STEP_TIME, 13), (E_SERIES_STEP_TIME, 50)])
def test_lock_step_stream_runs_at_the_controllers_rate_and_holds_the_command(step_time, cycles):
    arms, stand_ins = make_arms(step_times=(step_time, step_time))
    stream = arms.open_stream(threaded=False)
    first, second = np.full(12, 0.01), np.linspace(-0.02, 0.02, 12)
    stream.command(first)
    assert arms.run_period() == cycles  # 0.1 s of 8 ms periods (the 13th starts at 96 ms), or of 2 ms
    moved = stand_ins[0].q - READY
    assert np.all(moved > 0) and np.all(moved < 0.01 * 0.1)  # integrated on the controller, ramped up
    stream.command(second)
    assert arms.run_period() == cycles
    for index, arm in enumerate(stand_ins):
        sent = arm.sent_speeds()
        assert len(sent) == 2 * cycles
        np.testing.assert_allclose(sent[:cycles], np.broadcast_to(first[6 * index: 6 * index + 6], (cycles, 6)))
        np.testing.assert_allclose(sent[cycles:], np.broadcast_to(second[6 * index: 6 * index + 6], (cycles, 6)))
        np.testing.assert_allclose(np.diff(speedj_times(arm)), step_time, atol=1e-9)
        assert [c.args[2] for c in arm.calls if c.name == "speedJ"] == [step_time] * 2 * cycles  # speedJ's time


def test_threaded_stream_sends_at_the_rtde_rate_on_the_wall_clock():
    arms, stand_ins = make_arms(clock=WallClock())
    stream = arms.open_stream(threaded=True)
    start = time.monotonic()
    for k in range(6):  # 10 Hz for 0.6 s
        stream.command(np.full(12, 0.001 * (k + 1)))
        time.sleep(0.1)
    elapsed = time.monotonic() - start
    arms.close()
    times = speedj_times(stand_ins[0])
    assert 0.6 * elapsed / CB_STEP_TIME < len(times) <= elapsed / CB_STEP_TIME + 2  # a shared CPU may drop cycles
    assert abs(np.median(np.diff(times)) - CB_STEP_TIME) < 0.002
    assert stand_ins[0].calls[-2].name == "speedStop" and stand_ins[0].calls[-1].name == "stopScript"


def test_watchdog_stops_the_arms_when_the_commands_stop_on_the_wall_clock():
    arms, stand_ins = make_arms(clock=WallClock())
    stream = arms.open_stream(threaded=True)
    for _ in range(3):
        stream.command(np.full(12, 0.02))
        last_command = time.monotonic()
        time.sleep(0.1)
    deadline = last_command + 1.0
    while stream.stop_reason is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert stream.stop_reason is not None and stream.stop_reason.startswith("watchdog")
    for arm in stand_ins:
        (stop,) = stops(arm)
        assert 0.15 < stop.t - last_command < 0.2 + 0.1  # two control periods, plus a shared CPU's slack
        assert speedj_times(arm).max() < stop.t  # nothing sent after the stop
    with pytest.raises(StreamStopped, match="watchdog"):
        stream.command(np.zeros(12))
    arms.close()


def test_watchdog_stops_after_two_control_periods_in_lock_step():
    arms, stand_ins = make_arms()
    stream = arms.open_stream(threaded=False)
    stream.command(np.full(12, 0.02))
    stream.run_for(1.0)
    (stop,) = stops(stand_ins[0])
    assert 0.2 < stop.t <= 0.2 + CB_STEP_TIME + 1e-9
    assert len(stand_ins[0].sent_speeds()) == 26  # cycles at 0, 8, ..., 200 ms


def test_an_exception_in_a_cycle_stops_both_arms():
    arms, stand_ins = make_arms()
    stream = arms.open_stream(threaded=False)
    stream.command(np.full(12, 0.01))
    arms.run_period()

    def broken():
        raise ConnectionError("RTDE receive: connection lost")

    arms.receives[1].getActualQ = broken
    arms.run_period()
    assert "ConnectionError: RTDE receive: connection lost" in stream.stop_reason
    assert all(len(stops(arm)) == 1 for arm in stand_ins)
    assert len(stand_ins[1].sent_speeds()) == 13  # the right arm got nothing after its reading failed
    with pytest.raises(StreamStopped):
        stream.command(np.zeros(12))


def test_a_bad_command_stops_the_arms_and_is_refused():
    arms, stand_ins = make_arms()
    stream = arms.open_stream(threaded=False)
    with pytest.raises(ValueError, match="finite"):
        stream.command(np.r_[np.full(11, 0.01), np.nan])
    assert all(len(stops(arm)) == 1 for arm in stand_ins)
    assert all(len(arm.sent_speeds()) == 0 for arm in stand_ins)


def test_no_command_outside_the_limits_reaches_the_controller():
    """Random commands up to 30x the speed limit for 40 s, driving the arms against the TCP box and a narrowed
    joint range: every speedJ the stand-in saw is within the limits, and the arms stayed inside."""
    lower, upper = READY - 0.08, READY + 0.08
    limits = ArmLimits(joint_lower=tuple(lower), joint_upper=tuple(upper),
                       tcp_low=(-0.40, -0.03, 0.08), tcp_high=(-0.34, 0.03, 0.12))
    arms, stand_ins = make_arms(limits=limits)
    stream = arms.open_stream(threaded=False)
    rng = np.random.default_rng(0)
    for step in range(400):
        bias = np.sign(np.sin(step / 37.0))  # long pushes one way, then the other
        stream.command(0.9 * bias + rng.normal(0, 0.3, 12))
        arms.run_period()
    for arm in stand_ins:
        sent = arm.sent_speeds()
        assert len(sent) == 400 * 13
        assert np.abs(sent).max() <= limits.joint_speed
        assert {c.args[1] for c in arm.calls if c.name == "speedJ"} == {limits.acceleration}
        assert limits.joints_inside(arm.q) and limits.tcp_outside(arm.q) == 0.0
    table = arms.log.arrays()
    assert table["command_clipped"].sum() > 0 and table["command_box_stopped"].sum() > 0
    assert table["command_range_stopped"].sum() + table["command_box_stopped"].sum() > 0
    assert len(table["reading_t"]) >= len(table["command_t"]) == 2 * 400 * 13


def test_limit_command_clips_and_stops_only_outward_motion():
    limits = ArmLimits(joint_lower=tuple(READY - 0.001), joint_upper=tuple(READY + 1.0))
    limited = limit_command(np.r_[-0.5, 0.5, 0.0, 0.0, 0.0, 0.0], READY, limits)
    assert limited.qd[0] == 0.0 and limited.range_stopped == 1  # would leave the range: stopped
    assert limited.clipped == 2
    back = limit_command(np.full(6, 0.01), READY - 0.01, limits)  # outside, moving back in: allowed
    assert back.range_stopped == 0
    with pytest.raises(ValueError, match="finite"):
        limit_command(np.full(6, np.inf), READY, limits)
    with pytest.raises(ValueError, match="acceleration must be <= max_acceleration"):
        ArmLimits(acceleration=2.0)


def test_start_is_refused_off_pose_and_allowed_on_it():
    off = READY.copy()
    off[3] += 0.05
    arms, _ = make_arms(q=(READY, off))
    with pytest.raises(StartRefused, match="right arm joint 3 is 0.0500 rad away"):
        arms.check_start(START)
    arms, _ = make_arms()
    check = arms.check_start(START)
    assert check.joint_gap == 0.0 and check.clock_rates == pytest.approx((1.0, 1.0))
    assert any("start check passed" in text for _, text in arms.log.events)


def test_start_is_refused_when_the_rates_or_clocks_disagree():
    arms, _ = make_arms(step_times=(CB_STEP_TIME, E_SERIES_STEP_TIME))
    with pytest.raises(StartRefused, match="125 Hz and 500 Hz"):
        arms.check_start(START)
    arms, stand_ins = make_arms()
    stand_ins[1].stalled = True
    with pytest.raises(StartRefused, match="clocks disagree"):
        arms.check_start(START)


def test_the_kinematics_are_the_sim_arms():
    from dom_tasks.agents.ur3 import READY_TCP_POSITION
    from dom_tasks.agents.ur3_model import CLAMP, UR3_DH

    assert UR3_DH_D == tuple(j.d for j in UR3_DH) and UR3_DH_A == tuple(j.a for j in UR3_DH)
    assert UR3_DH_ALPHA == tuple(j.alpha for j in UR3_DH)
    np.testing.assert_allclose(CLAMP_TCP_OFFSET, CLAMP.tcp_offset)
    x, y, z = READY_TCP_POSITION  # in base_link; the controller's base frame is it turned by pi about z
    np.testing.assert_allclose(tcp_position(READY), [-x, -y, z], atol=1e-6)


def test_importing_the_bridge_loads_neither_library_and_a_missing_one_names_the_extra(monkeypatch):
    probe = "import json, sys, dom_tasks.real.arms, dom_tasks.real.streamer; print(json.dumps(sorted(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True, timeout=120)
    loaded = json.loads(done.stdout.strip().splitlines()[-1])
    heavy = ("rtde_control", "rtde_receive", "pyrealsense2", "sapien", "mani_skill", "warp")
    assert [m for m in loaded if m.split(".")[0] in heavy] == []
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)  # as if not installed
    with pytest.raises(MissingRealExtra, match=r'pip install "dom\[real\]".*libusb-1.0-0'):
        import_real("pyrealsense2")


def test_stream_options_name_what_is_allowed():
    with pytest.raises(ValueError, match="watchdog_periods must be a positive finite number"):
        StreamOptions(watchdog_periods=0)
    with pytest.raises(ValueError, match="hosts must be two different host names"):
        ArmsOptions(hosts=("a", "a"))
