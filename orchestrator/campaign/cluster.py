"""The Dask cluster of a campaign's runs and a tune's trials: a LocalCluster here, or a running scheduler's.

:func:`connected` is the one set-up both ``campaign run`` (:mod:`.runner`)
and ``campaign tune`` (:mod:`.tune`) use.  Without a scheduler address
(``--scheduler``, else Dask's own ``DASK_SCHEDULER_ADDRESS``) a
``LocalCluster`` of N single-threaded worker processes is started (N = the
machine's cores by default, at most one per task to do) and closed at the
end, with a scratch folder its runs share (removed at the end, with what a
killed worker left there); with one, the client connects to that scheduler
(its workers need this package installed and the FMU folder at the same
path, e.g. on a shared file system).

A LocalCluster listens on 127.0.0.1 only: its scheduler, workers, nannies
and dashboard (the dashboard on a free port unless ``dashboard_address``
says otherwise; None: no dashboard).  A running scheduler is trusted with
everything: whoever controls it runs code in the workers and in this
client.  Reach one you do not run on this machine over ``tls://`` with a
certificate (``security``: a ``distributed.Security``, :func:`tls_security`;
by default Dask's ``distributed.comm.tls.*`` configuration) or through an
SSH tunnel.
"""

from __future__ import annotations

import logging
import os
import shutil
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field

#: where a LocalCluster listens: this machine only
LOOPBACK = "127.0.0.1"
#: a LocalCluster's dashboard by default: this machine only, a free port
DASHBOARD = f"{LOOPBACK}:0"


@dataclass
class Connection:
    """A client connected to the campaign's cluster, and what the caller reports of it."""

    client: object
    #: the scheduler's address as the client reached it
    scheduler: str
    #: the folder the runs of a LocalCluster share (None on a scheduler's workers: their own temporary folder)
    scratch_root: str | None = None
    #: the dashboard's link (None: none)
    dashboard: str | None = None
    #: the addresses the LocalCluster's dashboard is bound to, read from its sockets ("host:port")
    dashboard_listens: list = field(default_factory=list)

    def workers(self) -> int:
        """The workers the scheduler knows now (at least 1)."""
        return len(self.client.scheduler_info().get("workers", {})) or 1


def tls_security(ca_file: str, cert: str, key: str | None = None):
    """The ``distributed.Security`` of a client that talks to a ``tls://`` scheduler with this CA, certificate and key."""
    from distributed import Security

    return Security(tls_ca_file=str(ca_file), tls_client_cert=str(cert), tls_client_key=None if key is None else str(key),
                    require_encryption=True)


def is_plain_remote(address: str) -> bool:
    """Whether ``address`` is a scheduler on another machine reached over plain TCP (neither encrypted nor authenticated)."""
    import ipaddress

    from distributed.comm.addressing import parse_address, parse_host_port

    scheme, location = parse_address(address, strict=False)
    if scheme != "tcp":  # tls://, or a transport that does not leave the machine (inproc://)
        return False
    host = parse_host_port(location, 0)[0] if location else ""
    if host == "localhost":
        return False
    try:
        return not ipaddress.ip_address(host).is_loopback
    except ValueError:  # a host name
        return True


def scheduler_address(explicit: str | None) -> str | None:
    """The scheduler to use: ``explicit``, else Dask's ``scheduler-address`` configuration, else None (a LocalCluster)."""
    if explicit:
        return explicit
    import dask

    return dask.config.get("scheduler-address", None) or None


@contextmanager
def connected(scheduler: str | None, workers: int | None, n_tasks: int, dashboard_address: str | None = None,
              security=None, scratch_prefix: str = "auvsync-campaign-"):
    """A :class:`Connection` to the scheduler (``scheduler`` or Dask's configuration) or to a new LocalCluster.

    ``workers``: the LocalCluster's worker processes (default: the cores), at most ``n_tasks``;
    ``dashboard_address``: where its dashboard listens (None: none); ``security``: a
    ``distributed.Security`` for the connection to a scheduler (None: Dask's configuration).
    The client, the LocalCluster and its scratch folder are closed and removed when the block ends.
    """
    from dask.distributed import Client

    address = scheduler_address(scheduler)
    cluster = None
    scratch_root = None if address else tempfile.mkdtemp(prefix=scratch_prefix)
    try:
        if address:
            client = Client(address, timeout="30s", security=security)
        else:
            cluster = _local_cluster(workers, n_tasks, dashboard_address)
            client = Client(cluster)
        try:
            conn = Connection(client, client.scheduler.address, scratch_root)
            if cluster is not None and dashboard_address is not None:
                conn.dashboard_listens = _listening(cluster.scheduler)
            try:
                conn.dashboard = (client.dashboard_link or None) if address or conn.dashboard_listens else None
            except Exception:  # no dashboard (bokeh missing)
                conn.dashboard = None
            yield conn
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()
        if scratch_root is not None:
            shutil.rmtree(scratch_root, ignore_errors=True)


def _local_cluster(workers: int | None, n_tasks: int, dashboard_address: str | None):
    """A LocalCluster of single-threaded worker processes on the loopback (at most one per task)."""
    import dask
    from dask.distributed import LocalCluster

    n = workers or os.cpu_count() or 1
    # without a dashboard the scheduler still starts its HTTP server (/info, /health...): no pages, a free loopback port
    quiet = dashboard_address is None
    with dask.config.set({"distributed.scheduler.http.routes": []} if quiet else {}):
        return LocalCluster(n_workers=min(n, n_tasks), threads_per_worker=1, processes=True, host=LOOPBACK,
                            dashboard_address=dashboard_address, worker_dashboard_address=None,
                            scheduler_kwargs={"dashboard": False, "dashboard_address": DASHBOARD} if quiet else None,
                            silence_logs=logging.ERROR)


def _listening(scheduler) -> list:
    """``host:port`` of every socket the (in-process) scheduler's dashboard is bound to."""
    from distributed.comm.utils import get_tcp_server_addresses

    server = getattr(scheduler, "http_server", None)
    if server is None:
        return []
    return [f"[{a[0]}]:{a[1]}" if ":" in a[0] else f"{a[0]}:{a[1]}" for a in get_tcp_server_addresses(server)]
