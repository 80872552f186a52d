"""Rigs for experiments: a ``udp://`` address, or the truth rig simulated in-process.

``open_rig("udp://127.0.0.1:PORT")`` talks to ``flexlink emulate`` or a real rig's front
end; ``open_rig("truth")`` is the truth rig (``flexlink.model.truth``) in this process,
with its sensors and its one-sample computation delay (``experiment.DelayedRig``), run
as fast as possible; ``open_rig("sim")`` is the paper's identified model, exact sensors.
"""

from __future__ import annotations

from flexlink.identify.experiment import DelayedRig
from flexlink.model.truth import TruthRig, truth_rig
from flexlink.runtime.rig import Rig


def truth_sim_rig(config: TruthRig | None = None, sample_time_s: float = 1e-3) -> Rig:
    """The truth rig ``config`` (default ``TruthRig()``) as an in-process ``Rig`` with its command delay."""
    from flexlink.runtime.sim_rig import SimRig

    setup = truth_rig(config)
    rig = SimRig(setup.plant, sample_time_s, setup.sensors)
    return DelayedRig(rig, setup.command_delay_samples) if setup.command_delay_samples else rig


def open_rig(
    address: str, sample_time_s: float = 1e-3, allow_remote: bool = False, key_file: str | None = None
) -> tuple[Rig, bool]:
    """The rig at ``address`` and whether it runs in real time (see the module docstring).

    A UDP rig authenticates with the shared session key (``key_file``, default the key
    ``flexlink emulate`` creates, ``runtime.keys.default_key_path``).
    """
    if address == "truth":
        return truth_sim_rig(None, sample_time_s), False
    if address == "sim":
        from flexlink.model.platform import paper_platform
        from flexlink.runtime.sim_rig import SimRig

        return SimRig(paper_platform(), sample_time_s), False
    if address.startswith("udp://"):
        from flexlink.runtime.addresses import parse_udp_url
        from flexlink.runtime.keys import default_key_path, load_key
        from flexlink.runtime.udp_rig import UdpRig

        key = load_key(key_file if key_file is not None else default_key_path())
        return UdpRig(*parse_udp_url(address, allow_remote), sample_time_s=sample_time_s, key=key), True
    raise ValueError(f"--rig must be udp://HOST:PORT, truth or sim, got {address!r}")
