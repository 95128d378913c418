"""Two hosts rehearsed (``bench/two_hosts.py``): two ``influence serve`` processes on
different ports, two workers each, sharing one PostgreSQL database (and, in one variant,
one Dask cluster that simulates every trial and one Redis store of simulated trials), and
one of them killed with SIGKILL.

A server that starts while another runs must leave the other's live drives alone (it
used to store a running drive as cut, and the drive's real end was then lost); bots on
both hosts complete; and once the killed host's heartbeat stops, the survivor stores the
killed host's drive as incomplete while its own drive runs on, and every participant
completes on the survivor.
"""

from __future__ import annotations

import contextlib

import pytest

from bench.two_hosts import BOTS_PER_HOST, rehearse, two_hosts
from tests.conftest import _throwaway_postgresql


@pytest.fixture(params=["own-processes", "dask"])
def hosts(request):  # type: ignore[no-untyped-def]
    """Two hosts on one throw-away database; with ``dask``, both send their trials to one
    2-worker ``LocalCluster`` (``--scheduler``), yielded too (else None), and share
    simulated trials in Redis (``--trial-store``)."""
    with contextlib.ExitStack() as stack:
        url = stack.enter_context(_throwaway_postgresql())
        scheduler = store = ""
        cluster = None
        if request.param == "dask":
            distributed = pytest.importorskip("distributed")
            cluster = stack.enter_context(
                distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                         dashboard_address=None)
            )  # fmt: skip
            scheduler = cluster.scheduler_address
            store = request.getfixturevalue("redis_url")
        a, b = stack.enter_context(two_hosts(url, scheduler, store))
        yield a, b, cluster


def test_two_hosts_share_a_database_and_only_a_killed_hosts_drives_are_cut(hosts):
    a, b, cluster = hosts
    report = rehearse(a, b)
    # A drive running on the first host while the second started: stored once, complete
    # (``end`` is sent only for a drive that ran to its end).
    assert report["early_drive_end"] == "end"
    assert report["early_drive_stored"] == [(0, True)]
    # Online participants on both hosts at once all complete.
    online = report["online"]
    assert online["errors"] == 0
    assert online["per_host_completed"] == [BOTS_PER_HOST, BOTS_PER_HOST]
    if cluster is not None:  # the cluster simulated them, in lockstep batches
        batches = cluster.scheduler.task_prefixes["simulate_trials"].state_counts["memory"]
        assert 1 <= batches <= 2 * BOTS_PER_HOST * 3
    # The killed host's socket closed; the survivor's drive ran on; the killed host's
    # drive was stored cut once its heartbeat stopped.
    assert report["killed_hosts_socket_closed"] is True
    assert report["survivors_drive_end"] == "end"
    assert report["survivors_drive_stored"] == [(0, True)]
    # Everyone finished on the survivor.
    assert report["finished"] == [{"kind": "done", "outcome": "completed"}] * 3
    assert report["stored"] == {
        "early": [(0, True), (1, True)],
        "cut": [(0, False), (1, True)],
        "kept": [(0, True), (1, True)],
    }
