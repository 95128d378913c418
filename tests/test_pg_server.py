"""With no PostgreSQL answering, the tests run a throw-away cluster of their own."""

from __future__ import annotations

import psycopg

from server.bots import free_port
from tests.pg_server import ENV, Server


def test_a_server_that_does_not_answer_is_replaced_by_an_own_cluster_removed_at_the_end(
    monkeypatch,
):
    monkeypatch.setenv(ENV, f"postgresql://postgres@127.0.0.1:{free_port()}/postgres")
    pg = Server()
    try:
        assert pg.cluster is None  # nothing is started before a test asks for PostgreSQL
        admin = pg.admin_url
        assert pg.cluster is not None and str(pg.cluster.port) in admin
        with psycopg.connect(admin, autocommit=True) as conn:
            conn.execute('CREATE DATABASE "own"')
            directory = conn.execute("SELECT current_setting('data_directory')").fetchone()[0]
        assert directory == str(pg.cluster.data)
        url = pg.database_url("own")
        assert url == f"postgresql+psycopg://postgres@127.0.0.1:{pg.cluster.port}/own"
        root = pg.cluster.root
    finally:
        pg.close()
    assert not root.exists()
    assert pg.cluster is None


def test_the_server_named_in_the_environment_is_used_when_it_answers(monkeypatch):
    ours = Server()
    try:
        monkeypatch.setenv(ENV, ours.admin_url)  # whichever this run uses: it answers
        pg = Server()
        assert pg.admin_url == ours.admin_url and pg.cluster is None
    finally:
        ours.close()
