"""Property: any small case either runs a few steps cleanly or is refused with one clear
CaseError naming a key."""

from __future__ import annotations

import contextlib
import re

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from sphflume import case as case_mod
from sphflume.flume import scene_from_case
from sphflume.runner import RunFailed, RunInterrupted, run_case

KEY = re.compile(r"\b(case|flow|flume|numerics|turbulence|run|output)\.\w+|--set|effect combination")


BAD = [
    "flow.s=0.0", "flow.s=0.15", "flow.ks=-0.001", "numerics.dp=0.03", "numerics.cfl=0.0",
    "numerics.cfl=1.2", "flume.wall_layers=2", "flume.mode='closed'", "turbulence.model='k_omega'",
    "numerics.viscosity='none'", "numerics.c0=0.5", "flow.H=-0.05", "run.spinup=5",
]


STRATEGIES = dict(
    H=st.floats(0.01, 0.12),
    s=st.floats(0.0005, 0.01),
    ks=st.floats(5e-5, 0.012),
    rows=st.floats(4.5, 20.0),
    cfl=st.floats(0.05, 1.0),
    layers=st.sampled_from([3, 4]),
    mode=st.sampled_from(["periodic", "buffers"]),
    model=st.sampled_from(["none", "smagorinsky", "mixing_length", "gotoh"]),
    ug=st.floats(-0.1, 0.1),
    bad=st.sampled_from([None] * len(BAD) + BAD),  # half the cases carry one invalid key
)


class _Grab:
    """A hook that keeps the simulation, to look at its state after the run."""

    name = "grab"
    sim = None

    def on_sample(self, sim, sample) -> None:
        self.sim = sim

    def state(self) -> dict:
        return {}

    def load_state(self, state: dict) -> None:
        pass


def _run_or_refuse(H, s, ks, rows, cfl, layers, mode, model, ug, bad):
    dp = H / rows
    overrides = [
        f"flow.H={H!r}", f"flow.s={s!r}", f"flow.ks={ks!r}", f"numerics.dp={dp!r}",
        f"numerics.cfl={cfl!r}", f"flume.wall_layers={layers}", f"flume.mode={mode}",
        f"turbulence.model={model}", f"flume.ghost_velocity={ug!r}",
        "flume.length_H=" + ("12" if mode == "buffers" else "2"),
        "run.end_time=1", "run.spinup=0.5",
    ]
    if bad is not None:
        overrides.append(bad)
    try:
        case = case_mod.load(None, overrides)
    except case_mod.CaseError as err:
        msg = str(err)
        assert "\n" not in msg and KEY.search(msg), msg
        event("refused")
        return
    # Every invalid key is refused; c0 = 0.5 m/s is legal where 10 u(H) stays below it, and
    # viscosity none is legal without a turbulence model.
    legal = {"numerics.c0=0.5"} | ({"numerics.viscosity='none'"} if model == "none" else set())
    assert bad is None or bad in legal, f"{bad} was accepted"
    event("ran")
    # 20 steps: clean, or stopped by a check with one message (RunFailed, exit 1)
    grab = _Grab()
    try:
        with contextlib.suppress(RunInterrupted):
            run_case(case, None, quiet=True, write=False, max_steps=20, hooks=[grab])
    except RunFailed as err:
        assert "\n" not in str(err) and "run stopped at step" in str(err), str(err)
        event("stopped by a check")
        return
    sim = grab.sim
    assert sim is not None and sim.step_count == 20
    fluid = sim.is_fluid
    scene = scene_from_case(case)
    mass0 = float(np.sum(scene.mass[scene.kind == 0]))
    assert float(np.sum(sim.field("mass")[fluid])) == pytest.approx(mass0, rel=1e-12)
    assert np.isfinite(sim.field("position")).all() and np.isfinite(sim.field("velocity")).all()
    assert sim.field("position")[fluid, 1].min() >= -0.5 * case.numerics.dp  # none below the bed


# derandomize: CI sees the same 40 cases every run; explore more with
# `pytest tests/test_case_property.py --hypothesis-seed=random` (or raise max_examples).
@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(**STRATEGIES)
def test_random_cases_run_or_are_refused(H, s, ks, rows, cfl, layers, mode, model, ug, bad):
    _run_or_refuse(H, s, ks, rows, cfl, layers, mode, model, ug, bad)


@pytest.mark.slow
@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(**STRATEGIES)
def test_many_random_cases_run_or_are_refused(H, s, ks, rows, cfl, layers, mode, model, ug, bad):
    _run_or_refuse(H, s, ks, rows, cfl, layers, mode, model, ug, bad)
