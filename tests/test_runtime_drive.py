"""The rig's drive logic (arming, latches, bounds, ack-based watchdog), the clock-offset
estimator and the key file, on constructed inputs and virtual times."""

import math
import os
import stat

import numpy as np
import pytest

from flexlink.runtime import keys
from flexlink.runtime.clock_offset import ClockOffset
from flexlink.runtime.drive import SAFE, Drive
from flexlink.runtime.packets import RigFault

HOLD = 0.05


def armed_drive(now=0.0):
    d = Drive(10.0, 100.0, HOLD)
    assert d.arm(now)
    return d


def test_disarmed_drive_applies_nothing_and_arming_starts_the_watchdog():
    d = Drive(10.0, 100.0, HOLD)
    d.sent(1, 0.0)
    d.hold(5.0, 0.0, False, 0.0)
    assert d.applied(0.001) == SAFE  # not armed: the command was not even held
    assert d.arm(1.0)
    assert d.applied(1.0 + HOLD - 1e-9) == SAFE  # armed, nothing sent yet: the safe command
    assert d.armed
    assert d.applied(1.0 + HOLD + 1e-3) == SAFE and not d.armed  # no command within the hold: tripped
    assert d.faults & RigFault.WATCHDOG


def test_bounds_and_freshness_are_checked_on_every_command():
    d = armed_drive()
    d.sent(7, 1.0)
    assert d.check(10.0, -100.0, 7, 1.001) == ("", 1.0)
    assert d.check(10.0 + 1e-9, 0.0, 7, 1.001)[0] == "limits"
    assert d.check(0.0, 1e300, 7, 1.001)[0] == "limits"
    assert d.check(math.nan, 0.0, 7, 1.001)[0] == "non_finite"
    assert d.check(1.0, 0.0, 8, 1.001)[0] == "ack"  # a sample the rig never sent
    assert d.check(1.0, 0.0, 7, 1.0 + HOLD + 1e-6)[0] == "old"
    assert d.check(1.0, 0.0, 7 + 4096, 1.001)[0] == "ack"  # same ring slot, other sample


def test_a_held_command_expires_by_the_age_of_its_data_not_its_arrival():
    d = armed_drive()
    d.sent(100, 2.0)
    reason, data_time = d.check(1.0, 2.0, 100, 2.04)  # arrives 40 ms after its sample was sent
    assert reason == ""
    d.hold(1.0, 2.0, False, data_time)
    assert d.applied(2.0 + HOLD - 1e-9) == (1.0, 2.0, False)
    assert d.applied(2.0 + HOLD + 1e-6) == SAFE and d.faults & RigFault.WATCHDOG


def test_commands_queued_by_a_stalled_host_are_never_applied():
    d = armed_drive()
    for k in range(100):
        d.sent(k, k * 1e-3)
    # the host stalled 5 s; 91 commands computed from samples before the stall now arrive at once
    reasons = [d.check(5.0, 0.0, k, 5.0 + k * 1e-3)[0] for k in range(9, 100)]
    assert reasons == ["old"] * 91


def test_estop_needs_the_reset_at_the_rig_and_then_an_arm():
    d = armed_drive()
    d.latch(RigFault.ESTOP)
    assert not d.armed
    assert not d.arm(1.0)  # ARM alone does not clear it (nor would a new session)
    d.reset_at_rig()
    assert not d.armed  # the reset alone does not arm either
    assert d.arm(1.0) and d.armed and d.faults == 0


def test_watchdog_trip_is_cleared_by_the_owners_arm():
    d = armed_drive()
    d.latch(RigFault.WATCHDOG)
    assert not d.armed and d.arm(2.0)


def test_clock_offset_ignores_a_bad_send_time_and_follows_a_real_step():
    rng = np.random.default_rng(3)
    c = ClockOffset(window=200, step_tol_s=2e-3, confirm=20)
    for _ in range(300):
        c.update(0.5 + rng.uniform(0, 3e-4))
    assert c.offset_s == pytest.approx(0.5, abs=1e-4)
    c.update(0.5 - 2.2)  # one packet with a send time 2.2 s in the future
    c.update(math.inf)
    assert c.offset_s == pytest.approx(0.5, abs=1e-4)
    for _ in range(19):
        c.update(0.5 + rng.uniform(0, 3e-4))
    assert c.offset_s == pytest.approx(0.5, abs=1e-4)
    for _ in range(25):  # the rig clock really steps by +0.1 s: delays drop by 0.1 s
        c.update(0.4 + rng.uniform(0, 3e-4))
    assert c.offset_s == pytest.approx(0.4, abs=1e-4)
    for _ in range(25):  # and back: delays grow by 0.1 s, agreeing with each other
        c.update(0.5 + rng.uniform(0, 3e-4))
    assert c.offset_s == pytest.approx(0.5, abs=1e-4)


def test_clock_offset_does_not_take_a_stalls_backlog_for_a_step():
    c = ClockOffset(window=200, step_tol_s=2e-3, confirm=20)
    for _ in range(100):
        c.update(0.5)
    for j in range(50):  # 50 packets queued during a 50 ms stall, all read at once
        c.update(0.5 + 0.05 - j * 1e-3)
    assert c.offset_s == pytest.approx(0.5)


def test_key_file_is_created_owner_only_and_shared_files_are_refused(tmp_path):
    path = tmp_path / "sub" / "rig.key"
    key, created = keys.load_or_create_key(path)
    assert created and len(key) == 32
    assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
    assert keys.load_or_create_key(path) == (key, False)
    os.chmod(path, 0o644)
    with pytest.raises(ValueError, match="readable by other users"):
        keys.load_key(path)
    os.chmod(path, 0o600)
    path.write_text("abc\n")
    with pytest.raises(ValueError, match="64 hex digits"):
        keys.load_key(path)
    with pytest.raises(ValueError, match="not found"):
        keys.load_key(tmp_path / "missing.key")


def _telemetry(stage, seen):
    from flexlink.runtime import packets as pk

    values = (0.0,) * 9
    return pk.SensorPacket(1, 1, 1e-3, *values, math.nan, 0, 0, 0, stage, seen, 0, 0, pk.SensorFlag.ARMED)


def test_stages_shorter_than_the_telemetry_interval_are_not_lost():
    from flexlink.control.supervisor import Stage as S
    from flexlink.runtime.remote import _Moves, _visited

    bit = lambda *stages: sum(1 << s for s in stages)  # noqa: E731
    # the brake lasted less than one telemetry interval: only the mask shows it
    assert _visited(_telemetry(S.STAGE2, bit(S.STAGE1, S.BRAKE, S.STAGE2)), S.STAGE1) == [S.BRAKE, S.STAGE2]
    # a move ended and the next began within one interval: old move's stages first
    assert _visited(_telemetry(S.BRAKE, bit(S.STAGE2, S.DONE, S.STAGE1, S.BRAKE)), S.STAGE2) == [
        S.DONE, S.STAGE1, S.BRAKE,
    ]  # fmt: skip
    assert _visited(_telemetry(S.STAGE1, bit(S.STAGE1)), S.STAGE1) == []
    moves = _Moves()
    for s in (S.IDLE, S.STAGE1, S.BRAKE, S.STAGE2, S.DONE, S.STAGE1, S.STAGE2, S.DONE):
        moves.stage(s)
    assert moves.completed == 1  # the second move never braked: not a completed two-stage move
