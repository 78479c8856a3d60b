"""Contact detection from the F/T normal forces: hysteresis, debounce, events, and the
touch-down detection within 10 ms of the physical contact in a walk."""

from __future__ import annotations

import numpy as np
import pytest
from _sensing import short_walk

from robust_mpc.exceptions import ProblemDefinitionError
from robust_mpc.locomotion.contact import (
    ContactDetector,
    touchdown_latencies,
    true_touchdowns,
)

W = 300.0  # robot weight [N]: thresholds 45 N (touch-down) and 15 N (lift-off)


def _run(det, forces, Ts=0.005):
    out = []
    for k, f in enumerate(forces):
        out += det.update(k * Ts, np.array([f, 200.0]))
    return out


def test_touchdown_and_liftoff_have_hysteresis():
    det = ContactDetector(W)
    det.reset([False, True])
    # 30 N is between the thresholds: no touch-down; 50 N is over: touch-down
    ev = _run(det, [0, 30, 30, 50, 30, 20, 16])
    assert [(e.kind, e.foot, e.t) for e in ev] == [("touchdown", 0, 0.015)]
    assert det.contact.tolist() == [True, True]
    # lift-off needs two ticks under 15 N
    det2 = ContactDetector(W)
    det2.reset([True, True])
    ev = _run(det2, [100, 10, 20, 10, 10, 0])
    assert [(e.kind, round(e.t, 3)) for e in ev] == [("liftoff", 0.02)]


def test_debounce_rejects_a_scuff_shorter_than_its_ticks():
    det = ContactDetector(W, touchdown_ticks=2)
    det.reset([False, True])
    assert _run(det, [0, 60, 0, 60, 0]) == []
    ev = _run(det, [60, 60])
    assert len(ev) == 1 and ev[0].kind == "touchdown"
    assert det.touchdowns == [(0.005, 0)]


def test_the_detector_names_bad_input():
    with pytest.raises(ProblemDefinitionError, match="weight must be a positive force"):
        ContactDetector(0.0)
    with pytest.raises(ProblemDefinitionError, match="0 < liftoff < touchdown <= 1"):
        ContactDetector(W, touchdown=0.1, liftoff=0.2)
    with pytest.raises(ProblemDefinitionError, match="touchdown_ticks must be an integer >= 1"):
        ContactDetector(W, touchdown_ticks=0)
    det = ContactDetector(W)
    with pytest.raises(ProblemDefinitionError, match="normal_forces must be 2 finite forces"):
        det.update(0.0, np.array([np.nan, 1.0]))
    with pytest.raises(ProblemDefinitionError, match="contact must have 2 entries"):
        det.reset([True])


def test_true_touchdowns_skip_scuffs_and_latencies_pair_them():
    t = np.arange(20) * 0.005
    f = np.zeros((20, 2))
    f[:, 1] = 100.0
    f[3:5, 0] = 20.0  # a 10 ms scuff
    f[10:, 0] = 200.0  # the touch-down at 0.05 s
    tt = true_touchdowns(t, f, Ts=0.005)
    assert tt == [(0.05, 0)]
    lat = touchdown_latencies(tt, [(0.015, 0), (0.055, 0)])
    assert lat == [pytest.approx(0.005)]
    assert np.isnan(touchdown_latencies(tt, [(0.3, 0)])[0])


@pytest.mark.physics
def test_touchdown_detection_fires_within_10_ms_of_the_physical_contact():
    """Under the documented noise and delay; the physical contact is MuJoCo's first
    sole-floor contact with a positive normal force (ground truth, per tick)."""
    log, ctx = short_walk()
    assert not log.fallen
    true = true_touchdowns(log.t, log.foot_forces, Ts=ctx.spec.generator.Ts)
    detected = [(e[0], e[1]) for e in log.info["contact_events"] if e[2] == "touchdown"]
    assert len(true) >= 3
    lat = np.array(touchdown_latencies(true, detected))
    assert np.all(np.isfinite(lat)), (true, detected)
    assert np.all(lat <= 0.010 + 1e-9), lat
    assert np.all(lat >= 0.0)
    # no spurious touch-down: one detection per physical touch-down
    assert len(detected) == len(true)
