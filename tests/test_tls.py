"""Studies through a TLS Dask scheduler, and one clear line for every way TLS is misconfigured.

The tests make their own certificates (a CA, the scheduler's for 127.0.0.1, a client's, an
expired client's, an unrelated CA), start `dask scheduler --protocol tls` and one `dask
worker` on 127.0.0.1, and end both by their process ids.
"""

import datetime
import ipaddress
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from scenarios import cluster
from scenarios.cli import main

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID

STUDY = """name = "tls"
base = "path_5"
sections = ["core"]
[grid]
"system.r" = [0.5, 1.0]
"""


def _key():
    return ec.generate_private_key(ec.SECP256R1())


def _cert(name, key, issuer=None, issuer_key=None, ca=False, ip=None, days=(-1, 30)):
    now = datetime.datetime.now(datetime.timezone.utc)
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    b = (x509.CertificateBuilder().subject_name(subject)
         .issuer_name(issuer.subject if issuer else subject).public_key(key.public_key())
         .serial_number(x509.random_serial_number())
         .not_valid_before(now + datetime.timedelta(days=days[0]))
         .not_valid_after(now + datetime.timedelta(days=days[1]))
         .add_extension(x509.BasicConstraints(ca=ca, path_length=None), critical=True))
    if ip:
        b = b.add_extension(x509.SubjectAlternativeName([x509.IPAddress(ipaddress.ip_address(ip))]),
                            critical=False)
    return b.sign(issuer_key or key, hashes.SHA256())


def _write(folder, name, cert, key):
    c, k = folder / f"{name}.pem", folder / f"{name}.key"
    c.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    k.write_bytes(key.private_bytes(serialization.Encoding.PEM,
                                    serialization.PrivateFormat.TraditionalOpenSSL,
                                    serialization.NoEncryption()))
    return str(c), str(k)


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    d = tmp_path_factory.mktemp("tls")
    ca_key, other_key = _key(), _key()
    ca = _cert("patternbench test CA", ca_key, ca=True)
    other = _cert("another CA", other_key, ca=True)
    out = {"ca": _write(d, "ca", ca, ca_key)[0], "other_ca": _write(d, "other", other, other_key)[0]}
    for name, days in (("server", (-1, 30)), ("client", (-1, 30)), ("expired", (-30, -1))):
        k = _key()
        out[name] = _write(d, name, _cert(name, k, ca, ca_key, ip="127.0.0.1", days=days), k)
    return out


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(proc):
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGTERM)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()


@pytest.fixture(scope="module")
def tls_scheduler(certs, tmp_path_factory):
    """(address, certs) of a TLS scheduler with one worker, both on 127.0.0.1."""
    port = _free_port()
    addr = f"tls://127.0.0.1:{port}"
    dask = [sys.executable, "-m"]
    tls = ["--tls-ca-file", certs["ca"], "--tls-cert", certs["server"][0],
           "--tls-key", certs["server"][1]]
    logs = tmp_path_factory.mktemp("tls_logs")
    env = {**os.environ, "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1",
           "MPLBACKEND": "Agg", "MALLOC_TRIM_THRESHOLD_": str(2 ** 30),
           "MALLOC_MMAP_THRESHOLD_": str(2 ** 30)}
    procs, files = [], []

    def log(name):
        files.append((logs / name).open("w"))
        return files[-1]
    try:
        procs.append(subprocess.Popen(
            dask + ["distributed.cli.dask_scheduler", "--protocol", "tls", "--host", "127.0.0.1",
                    "--port", str(port), "--no-dashboard", *tls],
            stdout=log("scheduler.log"), stderr=subprocess.STDOUT, env=env))
        wtls = ["--tls-ca-file", certs["ca"], "--tls-cert", certs["client"][0],
                "--tls-key", certs["client"][1]]
        procs.append(subprocess.Popen(
            dask + ["distributed.cli.dask_worker", addr, "--nthreads", "1", "--nworkers", "1",
                    "--no-dashboard", "--host", "127.0.0.1", *wtls],
            stdout=log("worker.log"), stderr=subprocess.STDOUT, env=env))
        sec = cluster.tls_security(certs["ca"], *certs["client"])
        deadline = time.monotonic() + 120
        while True:
            try:
                client = cluster.connect(addr, sec)
                client.wait_for_workers(1, timeout=60)
                client.close()
                break
            except Exception:   # noqa: BLE001 - not up yet
                if time.monotonic() > deadline:
                    raise
                time.sleep(1)
        yield addr
    finally:
        for p in reversed(procs):
            _stop(p)
        for f in files:
            f.close()


@pytest.fixture
def quick(monkeypatch):
    """Refusals within a few seconds, and no TLS settings from the environment."""
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", "5s")
    for k in list(os.environ):
        if k.startswith("DASK_DISTRIBUTED__COMM__TLS"):
            monkeypatch.delenv(k)


def _study(tmp_path):
    sfile = tmp_path / "s.toml"
    sfile.write_text(STUDY)
    return sfile


def _one_line(capsys):
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert len(err) == 1 and err[0].startswith("patternbench: "), err
    assert "Traceback" not in err[0]
    return err[0]


def test_a_study_runs_through_the_tls_scheduler(tls_scheduler, certs, tmp_path, capsys, quick):
    out = tmp_path / "out"
    argv = ["study", str(_study(tmp_path)), "--out", str(out), "--scheduler", tls_scheduler,
            "--tls-ca-file", certs["ca"], "--tls-cert", certs["client"][0],
            "--tls-key", certs["client"][1], "--quiet"]
    assert main(argv) == 0
    rows = (out / "study.csv").read_text().splitlines()
    assert len(rows) == 3 and all(",ok," in r for r in rows[1:])


@pytest.mark.parametrize("case", ["no credentials", "wrong CA", "expired certificate",
                                  "mismatched key", "plain tcp", "only some options"])
def test_every_misconfiguration_is_one_line_exit_2_and_nothing_written(
        case, tls_scheduler, certs, tmp_path, capsys, quick):
    port = tls_scheduler.rsplit(":", 1)[1]
    ca, (cert, key), (old, old_key) = certs["ca"], certs["client"], certs["expired"]
    opts = {"no credentials": (tls_scheduler, []),
            "wrong CA": (tls_scheduler, ["--tls-ca-file", certs["other_ca"], "--tls-cert", cert,
                                         "--tls-key", key]),
            "expired certificate": (tls_scheduler, ["--tls-ca-file", ca, "--tls-cert", old,
                                                    "--tls-key", old_key]),
            "mismatched key": (tls_scheduler, ["--tls-ca-file", ca, "--tls-cert", cert,
                                               "--tls-key", certs["server"][1]]),
            "plain tcp": (f"tcp://127.0.0.1:{port}", []),
            "only some options": (tls_scheduler, ["--tls-ca-file", ca])}[case]
    expect = {"no credentials": "--tls-ca-file", "wrong CA": "not signed by the CA",
              "expired certificate": "expired", "mismatched key": "does not belong to --tls-cert",
              "plain tcp": "tls://HOST:PORT", "only some options": "all three"}[case]
    out = tmp_path / "out"
    addr, extra = opts
    assert main(["study", str(_study(tmp_path)), "--out", str(out), "--scheduler", addr,
                 *extra, "--quiet"]) == 2
    assert expect in _one_line(capsys)
    assert not out.exists()


def test_leaders_and_run_take_the_same_options(tls_scheduler, certs, tmp_path, capsys, quick):
    bad = ["--scheduler", tls_scheduler, "--tls-ca-file", certs["other_ca"],
           "--tls-cert", certs["client"][0], "--tls-key", certs["client"][1]]
    out = tmp_path / "out"
    assert main(["leaders", "path_5", "--extra", "1", "--out", str(out), *bad]) == 2
    assert "not signed by the CA" in _one_line(capsys) and not out.exists()
    assert main(["run", "path_5", "--out", str(out), "--no-report", "--quiet", *bad]) == 2
    assert "not signed by the CA" in _one_line(capsys) and not out.exists()
    good = ["--scheduler", tls_scheduler, "--tls-ca-file", certs["ca"],
            "--tls-cert", certs["client"][0], "--tls-key", certs["client"][1]]
    assert main(["run", "path_5", "--out", str(out), "--no-report", "--quiet", *good]) == 0
    assert (out / "results.json").exists()
    assert Path(certs["ca"]).exists()


def test_dask_configuration_applies_without_options(tls_scheduler, certs, tmp_path, monkeypatch,
                                                    quick):
    """No --tls-* options: Dask's own TLS settings (here from the environment) are used."""
    import dask
    monkeypatch.setenv("DASK_DISTRIBUTED__COMM__TLS__CA_FILE", certs["ca"])
    monkeypatch.setenv("DASK_DISTRIBUTED__COMM__TLS__CLIENT__CERT", certs["client"][0])
    monkeypatch.setenv("DASK_DISTRIBUTED__COMM__TLS__CLIENT__KEY", certs["client"][1])
    dask.config.refresh()
    try:
        out = tmp_path / "out"
        assert main(["study", str(_study(tmp_path)), "--out", str(out), "--scheduler",
                     tls_scheduler, "--quiet"]) == 0
        assert (out / "study.csv").read_text().count(",ok,") == 2
    finally:
        monkeypatch.undo()
        dask.config.refresh()
