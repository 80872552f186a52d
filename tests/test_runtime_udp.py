"""The UDP rig against the emulator process on 127.0.0.1: sessions, drive hold and brake,
e-stop, and garbage, invalid packets and unknown versions on both sides."""

import math
import random
import re
import select
import socket
import struct
import subprocess
import sys
import threading
import time
import zlib

import pytest

from flexlink.control.controller import TwoStageController
from flexlink.control.paper import paper_controller_parameters
from flexlink.control.safety import FaultCode
from flexlink.control.supervisor import Stage
from flexlink.runtime import packets as pk
from flexlink.runtime.adapters import SafetyController
from flexlink.runtime.log import ExperimentLog, read_log
from flexlink.runtime.loop import LOG_COLUMNS, run_loop
from flexlink.runtime.timing import RealTimeClock
from flexlink.runtime.udp_rig import UdpRig

HOLD_TIMEOUT_S = 0.5


@pytest.fixture(scope="module")
def emulator():
    cmd = [sys.executable, "-m", "flexlink.runtime.emulator", "--port", "0", "--hold-timeout", str(HOLD_TIMEOUT_S)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 60.0)
        line = proc.stdout.readline() if ready else ""
        match = re.search(r"udp://127\.0\.0\.1:(\d+)", line)
        assert match, f"emulator did not start: {line!r}"
        yield proc, int(match.group(1))
        assert proc.poll() is None, "the emulator died"
    finally:
        proc.kill()
        proc.wait(timeout=10)
        proc.stdout.close()


@pytest.fixture
def raw():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    try:
        yield sock
    finally:
        sock.close()


def sensors_until(sock, predicate, timeout_s=3.0):
    """Sensor packets received on ``sock`` until one satisfies ``predicate`` (that one is last)."""
    seen = []
    give_up = time.monotonic() + timeout_s
    while time.monotonic() < give_up:
        try:
            data, _ = sock.recvfrom(pk.MAX_DATAGRAM)
        except TimeoutError:
            break
        packet = pk.decode(data)
        seen.append(packet)
        if predicate(packet):
            return seen
    pytest.fail(f"no matching sensor packet within {timeout_s} s ({len(seen)} received)")


def garbage(session):
    rng = random.Random(1)
    valid = pk.encode(pk.CommandPacket(session, 1, 0, 1.0, 0.0, 0.0, brake=False))
    yield from (bytes(rng.randrange(256) for _ in range(rng.randrange(1, 200))) for _ in range(40))
    body = valid[:4] + bytes([7]) + valid[5:-4]  # unknown version 7, checksum made right
    yield body + struct.pack("<I", zlib.crc32(body))
    yield valid[:-4] + b"\0\0\0\0"  # bad checksum
    yield valid[:30]  # truncated
    yield valid + bytes(600)  # oversize
    yield b"\0" * 48
    yield pk.encode(pk.CommandPacket(session ^ 1, 2, 0, 5.0, 0.0, 0.0, brake=False))  # foreign session
    nan_cmd = struct.pack("<Iddd", 0, math.nan, 0.0, 0.0)
    body = pk.HEADER.pack(pk.MAGIC, 1, pk.Kind.COMMAND, 0, session, 3) + nan_cmd
    yield body + struct.pack("<I", zlib.crc32(body))  # NaN motor voltage


def test_garbage_is_rejected_and_the_emulator_keeps_serving(emulator, raw):
    proc, port = emulator
    addr = ("127.0.0.1", port)
    raw.sendto(pk.encode(pk.Hello(1234, 1e-3)), addr)
    before = sensors_until(raw, lambda p: True)[-1].rejected
    datagrams = list(garbage(1234))
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        other.bind(("127.0.0.1", 0))
        other.settimeout(2.0)
        for d in datagrams[:-2]:
            other.sendto(d, addr)
    for d in datagrams[-2:]:  # from the session's own address: wrong session, NaN command
        raw.sendto(d, addr)
    last = sensors_until(raw, lambda p: p.rejected >= before + len(datagrams))[-1]
    assert last.rejected == before + len(datagrams)
    assert last.command_seq == 0 and last.V_m_applied == 0.0  # nothing reached the drive
    assert proc.poll() is None
    # a fresh session still works: its command is applied
    raw.sendto(pk.encode(pk.Hello(99, 1e-3)), addr)
    raw.sendto(pk.encode(pk.CommandPacket(99, 1, 0, 0.25, 0.0, 0.0, brake=False)), addr)
    applied = sensors_until(raw, lambda p: p.session == 99 and p.command_seq == 1)[-1]
    assert applied.V_m_applied == 0.25 and not applied.flags & pk.SensorFlag.DRIVE_TRIPPED
    raw.sendto(pk.encode(pk.Bye(99)), addr)


def test_drive_holds_the_last_command_then_brakes(emulator, raw):
    _, port = emulator
    addr = ("127.0.0.1", port)
    raw.sendto(pk.encode(pk.Hello(7, 1e-3)), addr)
    raw.sendto(pk.encode(pk.CommandPacket(7, 1, 0, 1.0, 0.0, 0.0, brake=False)), addr)
    seen = sensors_until(raw, lambda p: p.flags & pk.SensorFlag.DRIVE_TRIPPED, timeout_s=HOLD_TIMEOUT_S + 5)
    held = [p for p in seen if p.command_seq == 1 and not p.flags & pk.SensorFlag.DRIVE_TRIPPED]
    assert held and all(p.V_m_applied == 1.0 and not p.flags & pk.SensorFlag.BRAKE_ENGAGED for p in held)
    assert held[-1].theta_m_time_s - held[0].theta_m_time_s >= 0.2  # held while no command came
    tripped = seen[-1]
    assert tripped.V_m_applied == 0.0 and tripped.V_p_applied == 0.0
    assert tripped.flags & pk.SensorFlag.BRAKE_ENGAGED
    # latched: a late command does not release it; a new session does
    raw.sendto(pk.encode(pk.CommandPacket(7, 2, 0, 1.0, 0.0, 0.0, brake=False)), addr)
    late = sensors_until(raw, lambda p: p.command_seq == 2)[-1]
    assert late.flags & pk.SensorFlag.DRIVE_TRIPPED and late.V_m_applied == 0.0
    raw.sendto(pk.encode(pk.Hello(8, 1e-3)), addr)
    fresh = sensors_until(raw, lambda p: p.session == 8)[-1]
    assert not fresh.flags & pk.SensorFlag.DRIVE_TRIPPED
    raw.sendto(pk.encode(pk.Bye(8)), addr)


def test_estop_latches_at_the_rig_and_faults_the_controller(emulator):
    _, port = emulator
    rig = UdpRig("127.0.0.1", port, phase_samples=5)
    controller = SafetyController(TwoStageController(paper_controller_parameters()))
    try:
        rig.start(time.monotonic())
        rig.write(0.5, 0.0, False)
        rig.emergency_stop()
        give_up = time.monotonic() + 3.0
        sample = rig.read(time.monotonic())
        while not sample.estop and time.monotonic() < give_up:
            time.sleep(0.002)
            sample = rig.read(time.monotonic())
        assert sample.estop
        out = controller.step(sample, time.monotonic(), False)
        assert out.stage == Stage.FAULT and out.fault == FaultCode.ESTOP
        assert (out.V_m, out.V_p, out.brake) == (0.0, 0.0, True)
    finally:
        rig.close()


class FakeRig(threading.Thread):
    """A rig front end that mixes garbage and protocol errors into a valid sensor stream."""

    def __init__(self):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(5.0)
        self.sent_valid = []
        self.done = threading.Event()

    def sensor(self, session, seq, theta_m=0.0, version=1):
        now = time.monotonic()
        p = pk.SensorPacket(session, seq, 1e-3, now, theta_m, now - 1e-4, 0.0, now - 1e-4, 0.0, now - 1e-4,
                            0.0, 0.0, 0, 0, pk.SensorFlag(3))  # fmt: skip
        data = pk.encode(p)
        if version != 1:
            body = data[:4] + bytes([version]) + data[5:-4]
            data = body + struct.pack("<I", zlib.crc32(body))
        return p, data

    def run(self):
        try:
            data, client = self.sock.recvfrom(pk.MAX_DATAGRAM)
            session = pk.decode(data).session
            rng = random.Random(2)
            with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
                other.bind(("127.0.0.1", 0))
                for seq in range(1, 41):
                    p, data = self.sensor(session, seq, theta_m=0.01 * seq)
                    self.sock.sendto(data, client)
                    self.sent_valid.append(p)
                    self.sock.sendto(bytes(rng.randrange(256) for _ in range(50)), client)  # magic
                    self.sock.sendto(self.sensor(session, seq + 1000, version=2)[1], client)  # version
                    self.sock.sendto(self.sensor(session ^ 5, seq + 1000)[1], client)  # session
                    self.sock.sendto(data[:-1] + bytes([data[-1] ^ 0xFF]), client)  # crc
                    self.sock.sendto(data, client)  # duplicate: stale
                    other.sendto(self.sensor(session, seq + 2000)[1], client)  # source
                    time.sleep(0.001)
        finally:
            self.done.set()


def test_udp_rig_rejects_garbage_and_invalid_packets_from_the_rig():
    fake = FakeRig()
    fake.start()
    rig = UdpRig("127.0.0.1", fake.sock.getsockname()[1], phase_samples=5, connect_timeout_s=5.0)
    try:
        rig.start(time.monotonic())
        assert fake.done.wait(10.0)
        time.sleep(0.05)
        sample = rig.read(time.monotonic())
    finally:
        rig.close()
        fake.sock.close()
    last = fake.sent_valid[-1]
    assert sample.seq == last.seq == 40 and sample.theta_m.value == last.theta_m
    assert sample.theta_m.valid and sample.gamma_coup.valid and not sample.v_tip.valid
    assert abs(sample.theta_m.time_s - last.theta_m_time_s) < 0.05  # same host clock, small offset
    counts = dict(rig.rejected)
    assert counts == {"magic": 40, "version": 40, "session": 40, "crc": 40, "stale": 40, "source": 40}


def test_connection_errors_are_clear():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as silent:
        silent.bind(("127.0.0.1", 0))
        rig = UdpRig("127.0.0.1", silent.getsockname()[1], connect_timeout_s=0.3)
        with pytest.raises(ConnectionError, match="no answer"):
            rig.start(time.monotonic())


def test_sample_time_mismatch_is_refused(emulator):
    _, port = emulator
    rig = UdpRig("127.0.0.1", port, sample_time_s=2e-3)
    with pytest.raises(ValueError, match="samples every 0.001 s"):
        rig.start(time.monotonic())


def test_a_short_run_over_udp_logs_every_cycle_and_ends_safe(emulator, raw, tmp_path):
    proc, port = emulator
    path = tmp_path / "udp.arrow"
    rig = UdpRig("127.0.0.1", port)
    controller = SafetyController(TwoStageController(paper_controller_parameters()))
    report = run_loop(rig, controller, 0.5, 1.0, RealTimeClock(), log=ExperimentLog(path, LOG_COLUMNS))
    df = read_log(path)
    assert len(df) == report.stats.cycles > 0
    assert df["fresh"].any() and (df["V_m"].abs() <= 10).all() and not df.isna().any().any()
    assert (df.loc[df["stage"] == Stage.FAULT, "brake"]).all()
    assert rig.sock is None and proc.poll() is None
    # the emulator serves the next session after the run's BYE
    raw.sendto(pk.encode(pk.Hello(5, 1e-3)), ("127.0.0.1", port))
    assert not sensors_until(raw, lambda p: True)[-1].flags & pk.SensorFlag.DRIVE_TRIPPED
