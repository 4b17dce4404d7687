"""A campaign exposes nothing beyond this machine unless asked, and reaches a cluster over TLS (issue 19).

- The sockets the campaign's own processes listen on (the CLI with its
  in-process scheduler and dashboard, the nannies, the workers, the runs'
  children) are read with psutil while a small campaign runs.
- A ``tls://`` scheduler and workers started here with temporary
  certificates (a CA and one certificate it signed, made with the
  ``cryptography`` package) run a 2-run campaign; a client without the
  certificates, or with one of another CA, is refused.
"""

from __future__ import annotations

import datetime
import ipaddress
import json
import os
import re
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from auvsync_orchestrator.campaign.cluster import is_plain_remote
from auvsync_orchestrator.campaign.records import CampaignDir

ROOT = Path(__file__).resolve().parent.parent
DASK = Path(sys.executable).parent / "dask"
#: about a second of wall time per run (with the process start): the sockets are read while runs are going on
SPEC = '[campaign]\nscenario = "case1"\nstop_time = 5.0\nrepetitions = 2\ntimeout_s = 120\n'


def _campaign(tmp_path: Path, *options, env=None) -> subprocess.Popen:
    spec = tmp_path / "two.toml"
    spec.write_text(SPEC)
    return subprocess.Popen([sys.executable, "-m", "auvsync_orchestrator", "campaign", "run", str(spec), "--out", str(tmp_path / "c"),
                             "--workers", "2", "--quiet", *options], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=ROOT, env=None if env is None else dict(os.environ, **env))


def _sockets_while_running(proc: subprocess.Popen) -> tuple:
    """Every bound inet socket without a peer (TCP listening, UDP bound) of ``proc`` and its descendants, until it ends:
    ({(ip, port): set of pids}, the pids seen)."""
    psutil = pytest.importorskip("psutil")  # installed with distributed
    seen, pids = {}, set()
    root = psutil.Process(proc.pid)
    while proc.poll() is None:
        try:
            family = [root] + root.children(recursive=True)
        except psutil.NoSuchProcess:
            break
        for p in family:
            try:
                conns = p.net_connections(kind="inet")
            except (psutil.NoSuchProcess, psutil.AccessDenied):
                continue
            pids.add(p.pid)
            for c in conns:
                if c.status == psutil.CONN_LISTEN or (c.type == socket.SOCK_DGRAM and not c.raddr):
                    seen.setdefault((c.laddr.ip, c.laddr.port), set()).add(p.pid)
        time.sleep(0.25)
    return seen, pids


def test_a_local_campaign_listens_on_127_0_0_1_only_and_prints_where_its_dashboard_is(fmu_dir, tmp_path):
    proc = _campaign(tmp_path, "--fmus", str(fmu_dir))
    seen, pids = _sockets_while_running(proc)
    out, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "2 run: ok 2" in out
    # the CLI (scheduler + dashboard), 2 nannies, 2 workers, at least one run's child
    assert len(pids) >= 6, (pids, seen)
    assert len(seen) >= 6, seen  # scheduler, dashboard, each nanny and worker
    assert {ip for ip, _ in seen} == {"127.0.0.1"}, seen
    m = re.search(r"Dask dashboard http://127\.0\.0\.1:(\d+)/status \(listening on 127\.0\.0\.1:(\d+)\)", err)
    assert m and m.group(1) == m.group(2), err
    assert seen[("127.0.0.1", int(m.group(2)))] == {proc.pid}  # the printed port is the dashboard's socket, in the CLI


def test_a_dashboard_on_every_interface_only_when_asked_and_said_so(fmu_dir, tmp_path):
    """``--dashboard-address :0`` is how a user asks for every interface: the one socket off 127.0.0.1, and the CLI says so."""
    proc = _campaign(tmp_path, "--fmus", str(fmu_dir), "--dashboard-address", ":0")
    seen, _ = _sockets_while_running(proc)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    exposed = [addr for addr in seen if addr[0] != "127.0.0.1"]
    assert len(exposed) == 1 and exposed[0][0] in ("0.0.0.0", "::"), seen
    assert f"listening on 0.0.0.0:{exposed[0][1]}: every interface, without authentication" in err, err


def test_no_dashboard_prints_none_and_still_listens_on_127_0_0_1_only(fmu_dir, tmp_path):
    proc = _campaign(tmp_path, "--fmus", str(fmu_dir), "--no-dashboard")
    seen, _ = _sockets_while_running(proc)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err
    assert "dashboard" not in err and {ip for ip, _ in seen} == {"127.0.0.1"}, (err, seen)


@pytest.mark.parametrize("options, message", [
    (["--dashboard-address", "8787"], "--dashboard-address: expected HOST:PORT"),
    (["--dashboard-address", "127.0.0.1:99999"], "a port 0-65535"),
    (["--dashboard-address", ":0", "--no-dashboard"], "contradict"),
    (["--scheduler", "tcp://127.0.0.1:1", "--no-dashboard"], "are for the LocalCluster"),
    (["--tls-ca-file", "ca.pem", "--tls-cert", "c.pem"], "for a tls:// scheduler"),
    (["--scheduler", "tcp://127.0.0.1:1", "--tls-ca-file", "ca.pem", "--tls-cert", "c.pem"], "is not tls://"),
    (["--scheduler", "tls://127.0.0.1:1", "--tls-cert", "c.pem"], "--tls-ca-file is needed"),
    (["--scheduler", "tls://127.0.0.1:1", "--tls-ca-file", "nowhere.pem", "--tls-cert", "nowhere.pem"], "--tls-ca-file nowhere.pem: no such file"),
    (["--scheduler", "tls://127.0.0.1:1"], "needs --tls-ca-file and --tls-cert"),
])
def test_bad_network_options_exit_2_naming_the_option(options, message, tmp_path, capsys):
    from auvsync_orchestrator.cli import main

    spec = tmp_path / "two.toml"
    spec.write_text(SPEC)
    assert main(["campaign", "run", str(spec), "--out", str(tmp_path / "c"), *options]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "c").exists()  # refused before anything was written


def test_plain_tcp_to_another_machine_is_what_the_warning_is_about():
    assert [is_plain_remote(a) for a in ("tcp://10.1.2.3:8786", "node7:8786", "tcp://[2001:db8::1]:8786")] == [True] * 3
    local = ("tcp://127.0.0.1:8786", "127.0.0.1:8786", "tcp://[::1]:8786", "tcp://localhost:8786", "tls://node7:8786")
    assert [is_plain_remote(a) for a in local] == [False] * 5


# ---- TLS ------------------------------------------------------------------------------------------------------------

def _certificates(folder: Path, name: str) -> dict:
    """A CA and one certificate it signed (for 127.0.0.1 and localhost, client and server), as PEM files."""
    x509 = pytest.importorskip("cryptography.x509")
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    now = datetime.datetime.now(datetime.timezone.utc)
    ca_key, key = ec.generate_private_key(ec.SECP256R1()), ec.generate_private_key(ec.SECP256R1())
    ca_name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"auvsync test CA {name}")])
    ca = (x509.CertificateBuilder().subject_name(ca_name).issuer_name(ca_name).public_key(ca_key.public_key())
          .serial_number(x509.random_serial_number()).not_valid_before(now - datetime.timedelta(minutes=5))
          .not_valid_after(now + datetime.timedelta(days=1))
          .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
          .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True, content_commitment=False,
                                       key_encipherment=False, data_encipherment=False, key_agreement=False,
                                       encipher_only=False, decipher_only=False), critical=True)
          .sign(ca_key, hashes.SHA256()))
    cert = (x509.CertificateBuilder().subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "127.0.0.1")]))
            .issuer_name(ca_name).public_key(key.public_key()).serial_number(x509.random_serial_number())
            .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(now + datetime.timedelta(days=1))
            .add_extension(x509.SubjectAlternativeName([x509.IPAddress(ipaddress.ip_address("127.0.0.1")), x509.DNSName("localhost")]),
                           critical=False)
            .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .sign(ca_key, hashes.SHA256()))
    files = {"ca": folder / f"{name}-ca.pem", "cert": folder / f"{name}.pem", "key": folder / f"{name}.key"}
    files["ca"].write_bytes(ca.public_bytes(serialization.Encoding.PEM))
    files["cert"].write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    files["key"].write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                               serialization.NoEncryption()))
    files["key"].chmod(0o600)
    return files


def stop_processes(procs) -> None:
    """Terminate the processes of a cluster one after the other, last started first (the workers leave while their
    scheduler still answers); kill those that do not end within 20 s."""
    for p in reversed(procs):
        p.terminate()
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _tls(files: dict) -> list:
    return ["--tls-ca-file", str(files["ca"]), "--tls-cert", str(files["cert"]), "--tls-key", str(files["key"])]


@pytest.fixture(scope="module")
def tls_cluster(tmp_path_factory):
    """A dask scheduler and 2 workers on tls://127.0.0.1, with certificates of a CA made here: (address, files)."""
    tmp = tmp_path_factory.mktemp("tls")
    files = _certificates(tmp, "cluster")
    info = tmp / "scheduler.json"
    procs = [subprocess.Popen([str(DASK), "scheduler", "--protocol", "tls", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(info), *_tls(files)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not (info.is_file() and info.stat().st_size):
            if time.monotonic() > deadline or procs[0].poll() is not None:
                pytest.fail("the TLS dask scheduler did not start")
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        procs.append(subprocess.Popen([str(DASK), "worker", "--scheduler-file", str(info), "--nworkers", "2", "--nthreads", "1",
                                       "--no-dashboard", "--host", "127.0.0.1", "--protocol", "tls", *_tls(files)],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        yield address, files, tmp
    finally:
        stop_processes(procs)


def _run(argv, env=None, timeout=300):
    done = subprocess.run([sys.executable, "-m", "auvsync_orchestrator", *argv], capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                          env=dict(os.environ, **(env or {})))
    print(done.stdout, done.stderr)
    return done


def test_a_campaign_runs_on_a_tls_scheduler_with_the_clusters_certificates(tls_cluster, fmu_dir, tmp_path):
    address, files, _ = tls_cluster
    assert address.startswith("tls://127.0.0.1:")
    spec = tmp_path / "two.toml"
    spec.write_text(SPEC.replace("stop_time = 5.0", "stop_time = 2.0"))
    done = _run(["campaign", "run", str(spec), "--out", str(tmp_path / "flags"), "--scheduler", address, "--fmus", str(fmu_dir),
                 "--quiet", *_tls(files)])
    assert done.returncode == 0, done.stderr
    assert "2 run: ok 2" in done.stdout and "warning" not in done.stderr
    records = CampaignDir(tmp_path / "flags").records()
    assert [r["status"] for r in records.values()] == ["ok", "ok"]
    assert all(r["worker"].startswith("tls://127.0.0.1:") for r in records.values()), records
    assert all(r["summary"]["steps"] == 200 and r["summary"]["final"]["sync_error_abs_max"] > 0 for r in records.values())
    # the same through Dask's own configuration (here its environment variables), without the flags
    env = {"DASK_SCHEDULER_ADDRESS": address, "DASK_DISTRIBUTED__COMM__TLS__CA_FILE": str(files["ca"]),
           "DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT": str(files["cert"]), "DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY": str(files["key"])}
    done = _run(["campaign", "run", str(spec), "--out", str(tmp_path / "config"), "--fmus", str(fmu_dir), "--quiet"], env=env)
    assert done.returncode == 0, done.stderr
    assert "2 run: ok 2" in done.stdout and f"scheduler {address}" in done.stderr


TUNE_SPEC = """[campaign]
scenario = "case1"
stop_time = 0.05
engine = "reference"
seed = 3
timeout_s = 120
[parameters]
"vehicles[1].y0" = { uniform = [-10.0, 0.0] }
[tune]
maximize = ["final.min_separation_m"]
n_trials = 3
"""


def test_a_tune_runs_on_a_tls_scheduler_with_the_same_flags_as_a_campaign(tls_cluster, fmu_dir, tmp_path):
    address, files, tmp = tls_cluster
    spec = tmp_path / "tune.toml"
    spec.write_text(TUNE_SPEC)
    fmus = ["--fmus", str(fmu_dir)]
    done = _run(["campaign", "tune", str(spec), "--out", str(tmp_path / "t"), "--scheduler", address, "--quiet", *fmus, *_tls(files)])
    assert done.returncode == 0, done.stderr
    assert "3 run: ok 3" in done.stdout and "warning" not in done.stderr
    records = CampaignDir(tmp_path / "t").records()
    assert sorted(records) == ["r000000", "r000001", "r000002"] and all(r["status"] == "ok" for r in records.values())
    assert all(r["worker"].startswith("tls://127.0.0.1:") for r in records.values()), records
    assert all(r["metrics"]["final.min_separation_m"] > 0 for r in records.values())
    # the flags are checked as a campaign's: a certificate of another CA is refused by the scheduler, a flag without tls://
    stranger = _certificates(tmp_path, "stranger")
    done = _run(["campaign", "tune", str(spec), "--out", str(tmp_path / "s"), "--scheduler", address, "--quiet", *fmus, *_tls(stranger)],
                env={"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "5s"})
    assert done.returncode == 2 and "cannot reach the Dask scheduler" in done.stderr, done.stderr
    assert not list((tmp_path / "s" / "records").glob("*"))
    done = _run(["campaign", "tune", str(spec), "--out", str(tmp_path / "n"), "--quiet", *fmus, *_tls(files)])
    assert done.returncode == 2 and "for a tls:// scheduler" in done.stderr and done.stderr.count("\n") == 1, done.stderr
    assert not (tmp_path / "n").exists()


def test_a_tls_scheduler_refuses_a_client_without_the_clusters_certificate(tls_cluster, fmu_dir, tmp_path):
    address, files, tmp = tls_cluster
    spec = tmp_path / "two.toml"
    spec.write_text(SPEC)
    stranger = _certificates(tmp_path, "stranger")  # a certificate of another CA
    done = _run(["campaign", "run", str(spec), "--out", str(tmp_path / "c"), "--scheduler", address, "--fmus", str(fmu_dir),
                 "--quiet", *_tls(stranger)], env={"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "5s"})
    assert done.returncode == 2 and "cannot reach the Dask scheduler" in done.stderr, done.stderr
    assert not list((tmp_path / "c" / "records").glob("*"))
    # plain TCP to the TLS port: refused too
    plain = "tcp://" + address.split("://", 1)[1]
    done = _run(["campaign", "run", str(spec), "--out", str(tmp_path / "p"), "--scheduler", plain, "--fmus", str(fmu_dir), "--quiet"],
                env={"DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "5s"})
    assert done.returncode == 2 and "cannot reach the Dask scheduler" in done.stderr, done.stderr
