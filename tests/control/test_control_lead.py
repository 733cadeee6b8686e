"""The residual policy's base (control/lead.py): impedance on previewed targets, the hover taper
and the closest-approach dock gate."""

from pathlib import Path

import numpy as np
import pytest
import torch

from spacecrawl.control.docking import DockGate, DockGateOptions
from spacecrawl.control.lead import LeadImpedanceController, LeadOptions
from spacecrawl.plan.track import load_track_plan
from spacecrawl.evaluate.runner import run_tracking

PLAN = Path(__file__).parents[1] / "data" / "case1-x"


@pytest.fixture(scope="module")
def plan():
    return load_track_plan(PLAN)


@pytest.fixture(scope="module")
def impedance(plan):
    return run_tracking(plan, "impedance")


@pytest.mark.slow
def test_no_lead_is_the_impedance_baseline(plan, impedance):
    res = run_tracking(plan, LeadImpedanceController(LeadOptions()))
    np.testing.assert_array_equal(res.series["achieved_base_pos"], impedance.series["achieved_base_pos"])
    np.testing.assert_array_equal(res.series["achieved_ee_pos"], impedance.series["achieved_ee_pos"])


@pytest.mark.slow
def test_previewed_body_targets_remove_the_body_lag(plan, impedance):
    # the servo-driven body trails a reference fed at t_k; 60 ms of preview takes most of that
    # trailing error away (measured 5.3 mm -> 2.2 mm mean on this plan)
    res = run_tracking(plan, LeadImpedanceController(LeadOptions(lead_base_s=0.06)))
    assert res.completed and not res.summary["body_collision"]
    lead, ref = res.summary["mean_error_m"]["base"], impedance.summary["mean_error_m"]["base"]
    assert lead < 0.6 * ref, (lead, ref)
    # the body preview moves the body, not the gait: the docks engage and release at the same steps
    # or within the gate's few steps
    for key in ("dock_engaged", "dock_released"):
        assert res.series[key].sum() == impedance.series[key].sum()


def _S(ee, docked):
    return torch.tensor([ee], dtype=torch.float64), torch.tensor([docked])


def _T(t, contact):
    return torch.tensor([t], dtype=torch.float64), torch.tensor([contact])


def _gate(gate, s, t):
    """One step of the batched gate for one robot whose EE targets sit at the origin."""
    (ee, docked), (time, contact) = s, t
    return gate(time, contact, ee, torch.zeros_like(ee), docked)


def test_settling_gate_docks_at_the_closest_approach():
    gate = DockGate(1, 1, DockGateOptions(tolerance=0.006, timeout=0.5, settle=2e-4))
    assert _gate(gate, _S([[0, 0, 0.03]], [False]), _T(0.0, [False]))[0].tolist() == [False]
    # inside the tolerance but still closing in by 1 mm per step: wait
    assert _gate(gate, _S([[0, 0, 0.005]], [False]), _T(0.02, [True]))[0].tolist() == [False]
    assert _gate(gate, _S([[0, 0, 0.004]], [False]), _T(0.04, [True]))[0].tolist() == [False]
    # stopped closing in (less than 0.2 mm in a step): dock here
    assert _gate(gate, _S([[0, 0, 0.0039]], [False]), _T(0.06, [True]))[0].tolist() == [True]


def test_settling_gate_still_times_out():
    gate = DockGate(1, 1, DockGateOptions(tolerance=0.006, timeout=0.1, settle=2e-4))
    _gate(gate, _S([[0, 0, 0.03]], [False]), _T(0.0, [False]))
    z = 0.0058
    for k, t in enumerate((0.02, 0.04, 0.06, 0.08)):  # approaching steadily: never settled
        assert not _gate(gate, _S([[0, 0, z - 0.001 * k]], [False]), _T(t, [True]))[0, 0]
    assert _gate(gate, _S([[0, 0, 0.0015]], [False]), _T(0.14, [True]))[0, 0]  # over 0.1 s late: dock anyway


def test_widening_gate_docks_a_late_ee_at_its_closest_approach_not_at_the_timeout():
    """An EE that swings past its touchdown point 5 mm off never enters a fixed 3 mm gate, so the
    timeout docks it wherever it is (here 12 mm off, receding). With the tolerance widening at
    25 mm/s it docks at its closest approach (5 mm), once the tolerance covers it and it stops closing in."""
    # distance to the touchdown point per 20 ms step after the contact start: closing, then receding
    path = [0.020, 0.012, 0.008, 0.006, 0.0053, 0.0050, 0.00505, 0.0056, 0.007, 0.009, 0.012]
    for widen, dock_step in ((0.0, None), (0.025, 6)):
        gate = DockGate(1, 1, DockGateOptions(tolerance=0.003, timeout=0.2, settle=2e-4, widen=widen))
        _gate(gate, _S([[0, 0, 0.03]], [False]), _T(0.0, [False]))
        docked_at = None
        for k, z in enumerate(path):
            if _gate(gate, _S([[0, 0, z]], [False]), _T(0.02 * (k + 1), [True]))[0, 0]:
                docked_at = k
                break
        if widen == 0.0:  # only the timeout (0.2 s after the contact start at 0.02 s) opens it
            assert docked_at == 10 and path[docked_at] == 0.012
        else:  # step 5 is inside (5.5 mm) but still closing in by 0.3 mm; step 6 has stopped
            assert docked_at == dock_step and path[docked_at] == 0.00505


def test_hover_taper_lowers_the_goal_onto_the_touchdown_point(plan):
    from spacecrawl.control.diffik import DiffIKController, DiffIKGains, TensorInputs
    from spacecrawl.control.interface import RobotState
    from spacecrawl.sim.engine import BatchSim

    sub = plan.subsampled(plan.robot.policy_hz)
    sim = BatchSim(plan.robot, plan.surface)
    ctrl = DiffIKController(DiffIKGains(hover=0.003, hover_taper=1.0))
    ctrl.reset(sim, sub)
    tg = sub.targets(0)
    tg.ee_pos[0, 0] = [0.3, 0.2, float(plan.surface.height(0.3, 0.2))]  # a touchdown point on the surface
    state = RobotState.from_sim(sim, 0.0)
    state.docked = np.zeros_like(state.docked)
    h = float(plan.surface.height(0.3, 0.2))
    for lateral, hover in ((0.0, 0.0), (0.001, 0.001), (0.02, 0.003)):
        state.ee_pos = state.ee_pos.copy()
        state.ee_pos[0, 0] = [0.3 + lateral, 0.2, h + 0.01]
        pos, _ = ctrl.ee_goals(TensorInputs(state, ctrl.bank.complete(tg), ctrl.device))
        assert float(pos[0, 0, 2]) == pytest.approx(h + hover, abs=1e-12)


def test_free_flight_body_lead_applies_only_while_no_arm_is_docked(plan):
    """free_lead_base_s: a robot with no dock holding gets its body targets that far ahead, one with
    a dock the usual lead_base_s; the EE targets keep their own lead either way."""
    from spacecrawl.plan.bank import PlanBank

    ctrl = LeadImpedanceController(LeadOptions(lead_base_s=0.06, lead_ee_s=0.02, free_lead_base_s=0.0))
    ctrl.bank = PlanBank.of(plan)
    ctrl.base_steps, ctrl.ee_steps, ctrl.free_base_steps = 3, 1, 0  # reset()'s values at 50 Hz
    k = np.array([40, 40])
    tg = ctrl.bank.targets(np.zeros(2, int), k)
    pv = ctrl.previewed(tg, flying=np.array([True, False]))
    g = ctrl.bank.gather
    np.testing.assert_array_equal(pv.base_pos[0], g("base_pos", np.array([0]), k[:1] + 0)[0])  # flying: no lead
    np.testing.assert_array_equal(pv.base_pos[1], g("base_pos", np.array([0]), k[:1] + 3)[0])  # docked: 60 ms
    np.testing.assert_array_equal(pv.ee_pos, g("ee_pos", np.zeros(2, int), k + 1))
    # the default (negative) keeps the docked lead in free flight too: the policies shipped before it
    default = LeadImpedanceController(LeadOptions(lead_base_s=0.06))
    default.bank = ctrl.bank
    default.base_steps, default.ee_steps, default.free_base_steps = 3, 0, 3
    np.testing.assert_array_equal(default.previewed(tg, np.array([True, False])).base_pos, default.previewed(tg).base_pos)


def test_lead_options_read_from_policy_json_with_the_gate_nested_or_flat():
    """policy.json's "base" is `asdict(LeadOptions)`, the gate nested; an export whose gate fields
    are flat (dock_tolerance, dock_settle) reads to the same options."""
    import dataclasses
    from spacecrawl.control.docking import DockGateOptions

    options = LeadOptions(lead_base_s=0.06, hover_taper=0.3, gate=DockGateOptions(tolerance=0.003, settle=2e-4))
    assert LeadOptions.from_json(dataclasses.asdict(options)) == options
    flat = {"lead_base_s": 0.06, "hover_taper": 0.3, "dock_tolerance": 0.003, "dock_settle": 2e-4}
    assert LeadOptions.from_json(flat) == options
    assert LeadImpedanceController(options).gains.dock_gate == options.gate
