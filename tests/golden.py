"""Golden vectors for the exported controllers: a closed-loop move's measurements and set-point events,
and the Python controller replayed on them (what the C export and the controller FMU must reproduce)."""

from flexlink.control.controller import Command, TwoStageController
from flexlink.model.platform import paper_platform
from flexlink.sim.simulator import simulate


class Recording(TwoStageController):
    """Logs the set-points the simulator gives, by sample, and every measurement."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.k, self.events, self.measurements = 0, {}, []

    def set_reference(self, theta):
        self.events[self.k] = theta
        super().set_reference(theta)

    def step(self, m):
        self.measurements.append(m)
        self.k += 1
        return super().step(m)


def closed_loop(params, reference, duration_s, stage2_enabled=True):
    """``(measurements, events, result)`` of a move on the paper's platform."""
    ctrl = Recording(params, stage2_enabled)
    res = simulate(paper_platform(), ctrl, reference, duration_s)
    return ctrl.measurements, ctrl.events, res


def replay_python(params, measurements, events, stage2_enabled=True) -> list[Command]:
    """A fresh controller's commands on recorded measurements and set-point events."""
    ctrl = TwoStageController(params, stage2_enabled)
    out = []
    for k, m in enumerate(measurements):
        if k in events:
            ctrl.set_reference(events[k])
        out.append(ctrl.step(m))
    return out
