"""The graph client's own rules, without a graph."""

import numpy as np

from contact_planner.graph_client import same_contacts


def test_same_contacts_in_any_order_within_the_tolerance():
    a = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0], [0.0, 0.05, 0.0]])
    assert same_contacts(a, a[[2, 0, 1]] + 0.002, 0.005)
    assert not same_contacts(a, a + np.array([0.006, 0.0, 0.0]), 0.005)
    assert not same_contacts(a, a[:2], 0.005)  # as many contacts, or not the same
    # Each contact has its own partner: two contacts near one of the other set's are not that set.
    b = np.array([[0.0, 0.0, 0.0], [0.001, 0.0, 0.0], [0.0, 0.05, 0.0]])
    assert not same_contacts(a, b, 0.005)
