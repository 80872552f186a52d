"""The host side (``UdpRig``) against a scripted rig on 127.0.0.1 that speaks the protocol with the
package's encoder: a 2^31 sequence jump reaches the int64 log column, one bad send time does not
make the readings stale, and forged or foreign packets are counted, not used."""

import math
import secrets
import socket
import threading
import time

import numpy as np

from flexlink.runtime import packets as pk
from flexlink.runtime.log import ExperimentLog, read_log
from flexlink.runtime.loop import LOG_COLUMNS
from flexlink.runtime.udp_rig import UdpRig

KEY = secrets.token_bytes(32)
TS = 1e-3


class ScriptedRig(threading.Thread):
    """Answers the handshake, then sends the SENSORS packets of ``script`` (seq, send-time shift)."""

    def __init__(self, script):
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(5.0)
        self.script = script
        self.go = threading.Event()
        self.done = threading.Event()

    def sensors(self, session, seq, shift_s=0.0, key=KEY):
        now = time.monotonic()
        flags = pk.SensorFlag.THETA_M_VALID | pk.SensorFlag.GAMMA_COUP_VALID | pk.SensorFlag.ARMED
        p = pk.SensorPacket(session, seq, TS, now + shift_s, 0.01, now, 0.0, now, 0.0, now, 0.0, 0.0, math.nan, 0,
                            0, 0, 0, 0, 0, 0, flags)  # fmt: skip
        return pk.encode(p, key, self.nc, self.nr)

    def run(self):
        try:
            data, client = self.sock.recvfrom(pk.MAX_DATAGRAM)
            hello = pk.decode(data, KEY)
            self.nc, self.nr = hello.nonce, secrets.token_bytes(16)
            self.sock.sendto(pk.encode(pk.Welcome(hello.session, TS, self.nr), KEY, self.nc), client)
            seq = 1
            while not self.go.is_set():  # handshake and phase learning: a steady stream
                self.sock.sendto(self.sensors(hello.session, seq), client)
                seq += 1
                time.sleep(TS)
            for jump, shift in self.script:
                seq += jump
                self.sock.sendto(self.sensors(hello.session, seq, shift), client)
                self.sock.sendto(self.sensors(hello.session, seq + 5, key=bytes(32)), client)  # forged
                time.sleep(TS)
        finally:
            self.done.set()


def test_sequence_jump_and_bad_send_time_neither_raise_nor_blind_the_host(tmp_path):
    script = [(1, 0.0)] * 30 + [(2**31, 0.0), (1, 2.2)] + [(1, 0.0)] * 30  # jump, then a send time 2.2 s ahead
    fake = ScriptedRig(script)
    fake.start()
    rig = UdpRig("127.0.0.1", fake.sock.getsockname()[1], phase_samples=5, connect_timeout_s=5.0, key=KEY)
    log = ExperimentLog(tmp_path / "jump.arrow", LOG_COLUMNS)
    samples = []
    try:
        rig.start(time.monotonic())
        fake.go.set()
        while not fake.done.is_set() or rig.link.wait_readable(0.0):
            rig.link.wait_readable(0.01)
            s = rig.read(time.monotonic())
            if s.fresh:
                samples.append((s, time.monotonic()))
    finally:
        rig.close()
        fake.sock.close()
    lost = [s.lost for s, _ in samples]
    assert max(lost) >= 2**31 - 1
    row = [0] * len(LOG_COLUMNS)
    row[[n for n, _ in LOG_COLUMNS].index("lost")] = max(lost)
    log.append(row)
    log.close()
    assert read_log(tmp_path / "jump.arrow")["lost"].iloc[0] == max(lost)  # int64 column, no overflow
    ages = np.array([now - s.theta_m.time_s for s, now in samples[-20:]])
    assert np.all(ages < 1.0)  # not poisoned: a bad send time 2.2 s off would age every reading by 2.2 s
    assert rig.rejected["auth"] >= len(script) - 5
