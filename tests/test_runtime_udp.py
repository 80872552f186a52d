"""The attack trial against the emulator process on 127.0.0.1, driven by the package's own
encoder (``UdpSession``) and a relay: strangers, replays, forgeries, sequence jumps, the
e-stop latch, stalls of either side, a flood, and the rig-side loop."""

import os
import re
import secrets
import select
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time

import pytest

from flexlink.runtime import packets as pk
from flexlink.runtime.keys import create_key
from flexlink.runtime.remote import run_remote
from flexlink.runtime.udp_rig import UdpRig, UdpSession

HOLD_S = 0.2
SESSION_S = 1.0


@pytest.fixture(scope="module")
def key_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("key") / "rig.key"
    create_key(path)
    return path


@pytest.fixture(scope="module")
def key(key_file):
    return bytes.fromhex(key_file.read_text())


@pytest.fixture(scope="module")
def emulator(key_file, tmp_path_factory):
    safety = tmp_path_factory.mktemp("safety") / "safety.toml"
    safety.write_text(f"[safety]\nhold_timeout_s = {HOLD_S}\nsession_timeout_s = {SESSION_S}\n")
    cmd = [sys.executable, "-m", "flexlink.runtime.emulator", "--port", "0", "--key", str(key_file),
           "--safety", str(safety)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        lines = []
        for _ in range(3):  # a line about the C loop may come first
            ready, _, _ = select.select([proc.stdout], [], [], 90.0)
            lines.append(proc.stdout.readline() if ready else "")
            match = re.search(r"udp://127\.0\.0\.1:(\d+)", lines[-1])
            if match:
                break
        assert match, f"emulator did not start: {lines!r}"
        assert "(exported C)" in lines[-1] or shutil.which("cc") is None, lines
        yield proc, int(match.group(1))
        assert proc.poll() is None, "the emulator died"
    finally:
        proc.kill()
        proc.wait(timeout=10)
        proc.stdout.close()


class Owner:
    """A host-side session built on ``UdpSession``: arms, sends commands, reads the echo."""

    def __init__(self, port, key, timeout_s=5.0):
        self.link = UdpSession("127.0.0.1", port, key)
        self.link.open()
        self.last = self.link.connect(1e-3, pk.LoopMode.HOST, 1, timeout_s)

    def command(self, V_m, seq=None, estop=False, ack=None):
        seq = self.link.next_seq() if seq is None else seq
        self.link.seq = max(self.link.seq, seq)
        ack = self.last.seq if ack is None else ack
        self.link.send(pk.CommandPacket(self.link.session, seq, ack, V_m, 0.0, 0.0, False, estop))
        return seq

    def pump(self, V_m, duration_s):
        """Send ``V_m`` every millisecond for ``duration_s``; return the sensor packets seen."""
        seen = []
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            self.link.wait_readable(1e-3)
            for _, p in self.link.drain():
                self.last = p
                seen.append(p)
            self.command(V_m)
        return seen

    def until(self, predicate, V_m=0.0, timeout_s=3.0):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for p in self.pump(V_m, 0.01):
                if predicate(p):
                    return p
        pytest.fail("no matching sensor packet")

    def close(self):
        self.link.close()


def applied(V_m):
    return lambda p: p.V_m_applied == V_m and p.flags & pk.SensorFlag.ARMED


def test_rig_side_loop_completes_a_move_and_a_host_loop_still_connects(emulator, key):
    # first in this file: the emulated link is still at rest, as before a real move
    _, port = emulator
    link = UdpSession("127.0.0.1", port, key)
    report = run_remote(link, 1e-3, 0.5, 9.0, decimation=10)
    assert report.moves == 1 and report.moves_completed == 1, report.format()
    assert report.ok and report.controller == "paper controller"
    rig = UdpRig("127.0.0.1", port, key=key, phase_samples=5)
    rig.start(time.monotonic())
    try:
        sample = rig.read(time.monotonic())
        assert not sample.drive_tripped and not sample.estop
    finally:
        rig.close()


def test_sigkill_of_flexlink_run_leaves_a_readable_log_and_a_free_rig(emulator, key_file, key, tmp_path):
    from flexlink.runtime.log import read_log, read_log_summary

    _, port = emulator
    log = tmp_path / "killed.arrow"
    cmd = [sys.executable, "-m", "flexlink.runtime.commands", "run", "--rig", f"udp://127.0.0.1:{port}",
           "--key", str(key_file), "--setpoints", "0.5", "--duration", "30", "--log", str(log)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        line = ""
        give_up = time.monotonic() + 60.0
        while "rig-side loop" not in line and time.monotonic() < give_up:  # notices may come first
            ready, _, _ = select.select([proc.stdout], [], [], 5.0)
            line = proc.stdout.readline() if ready else ""
        assert "rig-side loop" in line
        give_up = time.monotonic() + 60.0
        while time.monotonic() < give_up:  # kill it mid-move, once the move shows in the flushed log
            time.sleep(0.2)
            if log.exists() and (read_log(log)["stage"] >= 1).any():
                break
        time.sleep(0.25)
    finally:
        proc.kill()
        proc.wait(timeout=10)
        proc.stdout.close()
    df = read_log(log)
    assert len(df) > 0 and read_log_summary(log) is None, (read_log_summary(log), df["fault"].max(), df.iloc[-1])
    assert (df["stage"] >= 1).any()  # the rig-side move had started
    time.sleep(SESSION_S + 0.3)  # the dead host's session times out at the rig
    owner = Owner(port, key)
    try:
        owner.until(applied(0.25), 0.25)
    finally:
        owner.close()


def test_stranger_and_second_client_cannot_take_over_a_live_session(emulator, key):
    _, port = emulator
    owner = Owner(port, key)
    try:
        owner.until(applied(0.25), 0.25)
        rejected_before = owner.last.rejected
        stranger = UdpSession("127.0.0.1", port, secrets.token_bytes(32))  # no key
        second = UdpSession("127.0.0.1", port, key)  # has the key, but a session is live
        for s in (stranger, second):
            s.open()
            s.hello(1e-3, pk.LoopMode.HOST, 1)
        # a stranger's command with the owner's session id and a plausible seq
        stranger.send(pk.CommandPacket(owner.link.session, owner.link.seq + 5, owner.last.seq, 5.0, 0.0, 0.0, False))
        seen = owner.pump(0.25, 0.2)
        assert all(p.V_m_applied in (0.0, 0.25) for p in seen)  # nothing but the owner's command
        assert seen[-1].V_m_applied == 0.25 and seen[-1].flags & pk.SensorFlag.ARMED
        assert seen[-1].rejected >= rejected_before + 3
        time.sleep(0.05)
        assert second.drain() == [] and second.welcome is None  # no WELCOME for the second client
        assert stranger.welcome is None
        stranger.close()
        second.close()
    finally:
        owner.close()


def test_forged_absurd_and_replayed_commands_are_never_applied(emulator, key):
    _, port = emulator
    owner = Owner(port, key)
    try:
        owner.until(applied(0.25), 0.25)
        link = owner.link
        forged = pk.encode(pk.CommandPacket(link.session, link.seq + 1, owner.last.seq, 4.0, 0.0, 0.0, False),
                           secrets.token_bytes(32), link.nonce_c, link.nonce_r)  # fmt: skip
        link.sock.sendto(forged, link.address)
        owner.command(1e300)  # authenticated but absurd
        owner.command(10.5)  # just above V_m_max
        old = owner.command(0.5)
        seen = owner.pump(0.25, 0.1)
        owner.command(0.75, seq=old)  # a replay of an accepted sequence number
        seen += owner.pump(0.25, 0.2)
        assert {p.V_m_applied for p in seen} <= {0.25, 0.5}
        assert all(p.flags & pk.SensorFlag.ARMED for p in seen)
    finally:
        owner.close()


def test_sequence_jumps_of_2_31_and_2_32_do_not_lock_anyone_out(emulator, key):
    _, port = emulator
    owner = Owner(port, key)
    try:
        owner.command(0.25, seq=2**31 + 5)
        owner.until(applied(0.25), 0.25)
        owner.command(0.5, seq=2**32 - 1)
        owner.link.seq = 2**32 - 1
        owner.until(applied(0.5), 0.5)  # 2^32 and beyond: 64-bit counters, no wrap
        assert owner.link.seq > 2**32
    finally:
        owner.close()
    again = Owner(port, key)  # a new session after the jumps starts from 1 again
    try:
        again.until(applied(0.125), 0.125)
    finally:
        again.close()


class Relay(threading.Thread):
    """127.0.0.1 relay between a host and the rig: records the host's datagrams and can stall them."""

    def __init__(self, port):
        super().__init__(daemon=True)
        self.rig = ("127.0.0.1", port)
        self.front = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.front.bind(("127.0.0.1", 0))
        self.back = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.back.bind(("127.0.0.1", 0))
        self.host = None
        self.captured = []
        self.stall_until = 0.0
        self.queue = []
        self.stop = False

    @property
    def port(self):
        return self.front.getsockname()[1]

    def run(self):
        while not self.stop:
            ready, _, _ = select.select([self.front, self.back], [], [], 0.01)
            now = time.monotonic()
            if self.queue and now >= self.stall_until:
                for data in self.queue:
                    self.back.sendto(data, self.rig)
                self.queue.clear()
            for sock in ready:
                data, addr = sock.recvfrom(pk.MAX_DATAGRAM)
                if sock is self.front:
                    self.host = addr
                    self.captured.append(data)
                    if now < self.stall_until:
                        self.queue.append(data)
                    else:
                        self.back.sendto(data, self.rig)
                elif self.host is not None:
                    self.front.sendto(data, self.host)

    def close(self):
        self.stop = True
        self.join(2.0)
        self.front.close()
        self.back.close()


def test_replayed_session_is_rejected_and_blocks_nobody(emulator, key):
    _, port = emulator
    relay = Relay(port)
    relay.start()
    try:
        owner = Owner(relay.port, key)
        owner.until(applied(0.25), 0.25)
        owner.close()  # BYE: the session is over
        time.sleep(0.05)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as attacker:
            attacker.bind(("127.0.0.1", 0))
            for data in relay.captured:  # the captured HELLO, ARM, commands and BYE
                attacker.sendto(data, ("127.0.0.1", port))
            for data in relay.captured:  # and again from the relay's own address
                relay.back.sendto(data, ("127.0.0.1", port))
        time.sleep(0.05)
        fresh = Owner(port, key)  # a replayed HELLO opened no session: nobody is locked out
        try:
            seen = fresh.pump(0.0, 0.2)
            assert all(p.V_m_applied == 0.0 for p in seen)  # no replayed command got through
            assert seen[-1].rejected >= len(relay.captured)
        finally:
            fresh.close()
    finally:
        relay.close()


@pytest.mark.parametrize("stall_s", [0.05, 0.5])
def test_a_stalled_host_never_gets_a_stale_command_applied(emulator, key, stall_s):
    _, port = emulator
    relay = Relay(port)
    relay.start()
    try:
        owner = Owner(relay.port, key)
        owner.until(applied(0.25), 0.25)
        relay.stall_until = time.monotonic() + stall_s  # as if the host were SIGSTOPped
        queued_from = owner.link.seq + 1
        owner.pump(0.5, stall_s)  # computed from pre-stall samples, delivered after it
        queued_to = owner.link.seq
        seen = owner.pump(0.25, 0.3)
        if stall_s > HOLD_S:
            assert any(p.flags & pk.SensorFlag.DRIVE_TRIPPED for p in seen)
            stale = [p for p in seen if queued_from <= p.command_seq <= queued_to and p.V_m_applied == 0.5]
            assert stale == []  # none of the queued commands reached the motor
            assert all(p.V_m_applied == 0.0 for p in seen)  # latched until the owner arms again
        else:
            assert seen[-1].V_m_applied == 0.25 and seen[-1].flags & pk.SensorFlag.ARMED
        owner.close()
    finally:
        relay.close()


def test_a_stopped_rig_applies_no_stale_command_after_it_resumes(emulator, key):
    proc, port = emulator
    owner = Owner(port, key)
    try:
        owner.until(applied(0.25), 0.25)
        os.kill(proc.pid, signal.SIGSTOP)
        try:
            owner.pump(0.5, 0.5)  # queued at the rig, acknowledging samples from before the stop
        finally:
            os.kill(proc.pid, signal.SIGCONT)
        seen = owner.pump(0.25, 0.3)
        after = [p for p in seen if p.seq > owner.last.seq - 200]
        assert not any(p.V_m_applied == 0.5 for p in after)
        assert any(p.flags & pk.SensorFlag.DRIVE_TRIPPED for p in seen)
    finally:
        owner.close()


def test_estop_stays_latched_across_sessions_until_reset_at_the_rig_then_arm(emulator, key):
    proc, port = emulator
    owner = Owner(port, key)
    owner.until(applied(0.25), 0.25)
    owner.command(0.0, estop=True)
    p = owner.until(lambda p: p.flags & pk.SensorFlag.ESTOP, 0.25)
    assert p.V_m_applied == 0.0 and not p.flags & pk.SensorFlag.ARMED
    owner.close()
    with pytest.raises(ConnectionError, match="latched: estop"):
        Owner(port, key, timeout_s=0.5)  # a new session (new HELLO) does not clear it
    time.sleep(SESSION_S + 0.3)  # the refused session times out
    os.kill(proc.pid, signal.SIGUSR2)  # the reset at the rig
    again = Owner(port, key)  # ... then the owner's ARM
    try:
        again.until(applied(0.25), 0.25)
    finally:
        again.close()


def test_a_flood_of_datagrams_neither_stops_the_rig_nor_the_session(emulator, key):
    _, port = emulator
    owner = Owner(port, key)
    stop = threading.Event()

    def flood():
        junk = [secrets.token_bytes(n) for n in (20, 72, 152, 400)]
        forged = pk.encode(pk.CommandPacket(owner.link.session, 2**60, 0, 9.0, 0.0, 0.0, False), bytes(32))
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            while not stop.is_set():
                for d in (*junk, forged):
                    try:
                        s.sendto(d, ("127.0.0.1", port))
                    except OSError:
                        pass

    try:
        owner.until(applied(0.25), 0.25)
        t = threading.Thread(target=flood, daemon=True)
        t.start()
        seen = owner.pump(0.25, 0.5)
        stop.set()
        t.join(2.0)
        assert {p.V_m_applied for p in seen} <= {0.25, 0.0}  # no forged command got through
        # the flood may have cost the owner's commands (the drive then braked); the session survives:
        owner.link.send(pk.Arm(owner.link.session, owner.link.next_seq(), True))
        owner.until(applied(0.25), 0.25)
    finally:
        stop.set()
        owner.close()


def test_connection_errors_name_the_cause(key):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(("127.0.0.1", 0))
        rig = UdpRig("127.0.0.1", silent.getsockname()[1], connect_timeout_s=0.3, key=key)
        with pytest.raises(ConnectionError, match="no session with the rig"):
            rig.start(time.monotonic())


def test_sigkill_of_the_rig_aborts_the_hosts_run(key_file, key, tmp_path):
    cmd = [sys.executable, "-m", "flexlink.runtime.emulator", "--port", "0", "--key", str(key_file),
           "--rig-loop", "python"]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        match, give_up = None, time.monotonic() + 90.0
        while match is None and time.monotonic() < give_up:  # notices may come first
            ready, _, _ = select.select([proc.stdout], [], [], 5.0)
            match = re.search(r"udp://127\.0\.0\.1:(\d+)", proc.stdout.readline() if ready else "")
        assert match
        link = UdpSession("127.0.0.1", int(match.group(1)), key)
        result = {}
        host = threading.Thread(target=lambda: result.update(r=run_remote(link, 1e-3, 0.5, 30.0)), daemon=True)
        host.start()
        give_up = time.monotonic() + 30.0
        while link.last_rig_seq < 500 and time.monotonic() < give_up:  # the move is under way
            time.sleep(0.05)
        proc.kill()
        host.join(30.0)
    finally:
        proc.kill()
        proc.wait(timeout=10)
        proc.stdout.close()
    report = result["r"]
    assert report.rig_silent and not report.ok
    assert report.telemetry_received > 0 and "went silent" in report.format()
