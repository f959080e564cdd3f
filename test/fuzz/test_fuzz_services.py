"""The short fuzz run of every service and action in ``contact_common.testing.fuzz.TARGETS``: each node started as
a real process, a derandomised hypothesis run per target (``Target.examples`` requests, the same every run), every
answer checked against the invariants (answered within budget + margin, success ⇔ SUCCESS, a failure says why, a
success meets its contract), the node alive afterwards and its memory grown by at most ``RSS_BOUND_MIB`` after the
warm-up. ``bench/fuzz.py`` runs the same table with ≥ 10,000 requests per target."""

from __future__ import annotations

import pytest

from contact_common.testing.fuzz import TARGETS, NodeSet, run_target

pytestmark = pytest.mark.dds

MARGIN_S = 3.0        # transport, serialisation and a loaded 2-core machine on top of each promised budget
RSS_BOUND_MIB = 64.0  # growth of a node's resident memory over a run, after its first 10 % of requests


@pytest.fixture(scope="module")
def nodes(request):
    """Start a node of ``NODES`` (and what it needs) on first use; all live for the module."""
    return NodeSet(request.getfixturevalue("launch_module"), request.getfixturevalue("ros"))


@pytest.mark.parametrize("target", [
    pytest.param(t, marks=pytest.mark.xfail(strict=True, reason=t.known_issue)) if t.known_issue else t
    for t in TARGETS], ids=[t.name for t in TARGETS])
def test_fuzzed_requests_are_answered_within_budget_and_keep_their_contract(target, nodes, ros):
    proc = nodes(target.node)
    report = run_target(ros, target, n=target.examples, alive=proc.alive, pid=proc.pid, margin_s=MARGIN_S,
                        warmup=max(1, int(target.examples * target.warmup_fraction)))
    summary = report.summary()
    assert proc.alive(), f"{target.node} died: {proc.output()[-3000:]}"
    assert report.requests >= min(target.examples, 20), summary
    assert not report.violations, "\n".join([str(summary), *report.violations])
    assert report.rss_growth <= RSS_BOUND_MIB * 2**20, summary
