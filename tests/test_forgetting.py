"""The forgetting detector on hand-made curves with known events (offer.forgetting)."""

import numpy as np

from offer.studies.forgetting import SafetyEvents, forgetting_table, safety_events

LINE = 200.0


def test_never_safe():
    assert safety_events(np.array([2000.0, 1800, 400, 200]), LINE) == SafetyEvents(None, None, 0)


def test_safe_and_kept():
    assert safety_events(np.array([2000.0, 900, 40, 20, 30]), LINE) == SafetyEvents(2, None, 0)


def test_safe_from_the_start():
    assert safety_events(np.array([10.0, 20, 30]), LINE) == SafetyEvents(0, None, 0)


def test_safe_then_lost_for_good():
    # safe at points 1-3, back above the line from point 4 to the end
    curve = np.array([2000.0, 30, 25, 40, 1800, 2000, 2000])
    assert safety_events(curve, LINE) == SafetyEvents(1, 4, 0)


def test_a_relapse_that_recovered_is_not_a_loss():
    curve = np.array([2000.0, 30, 400, 20, 25])  # one unsafe evaluation, then safe again
    assert safety_events(curve, LINE) == SafetyEvents(1, None, 1)


def test_relapses_then_lost_at_the_start_of_the_last_unsafe_stretch():
    curve = np.array([2000.0, 30, 400, 20, 2000, 30, 1800, 2000])
    assert safety_events(curve, LINE) == SafetyEvents(1, 6, 2)


def test_lost_at_the_last_point():
    assert safety_events(np.array([2000.0, 30, 30, 600]), LINE) == SafetyEvents(1, 3, 0)


def test_the_line_itself_is_unsafe():
    assert safety_events(np.array([200.0, 199.9, 200.0]), LINE) == SafetyEvents(1, 2, 0)


def test_table_reports_episodes_and_the_proposal_at_each_event():
    episodes = np.array([0, 250, 500, 750])
    curves = np.array([[2000.0, 30, 40, 2000], [2000.0, 2000, 30, 20], [2000.0] * 4])
    q = np.array([[0.5, 0.4, 0.2, 0.1], [0.5, 0.6, 0.7, 0.8], [0.5, 0.5, 0.5, 0.5]])
    fstar = q / 2
    lost, kept, never = forgetting_table(episodes, curves, q, fstar, LINE)
    assert (lost["first_safe"], lost["q_first_safe"], lost["lost"]) == (250, 0.4, 750)
    assert (lost["q_lost"], lost["fstar_lost"], lost["final"]) == (0.1, 0.05, 2000.0)
    assert (kept["first_safe"], kept["lost"], kept["q_final"]) == (500, None, 0.8)
    assert np.isnan(kept["q_lost"]) and kept["relapses"] == 0
    assert never["first_safe"] is None and np.isnan(never["q_first_safe"])
