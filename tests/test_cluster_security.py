"""The Dask paths (issue 11, items 4 and 5).

Item 4: the default local cluster is private. Each attack (a client without credentials,
a client with credentials of its own, a raw TLS or plain TCP connection, the HTTP routes)
is tried while the cluster runs, and must fail.

Item 5: a real distributed engine: ``dask scheduler`` and ``dask worker`` started as
separate processes on 127.0.0.1; a basin map and a sweep through ``--scheduler tcp://...``
give the same numbers as in-process (``--scheduler none``). Same compiled shape as
tests/test_sweep.py (8 states x 400 steps), so the worker compiles one chunk kernel.
"""

from __future__ import annotations

import gc
import json
import socket
import ssl
import subprocess
import sys
import time
import urllib.error
import urllib.request

import pytest

from pdav.cli import main
from pdav.integrate import cluster
from pdav.integrate.cluster import ClusterError, open_client


@pytest.fixture(autouse=True)
def _collect_failed_clients():
    """Collect clients that failed to connect now, at a safe point: collected later, inside
    another client's start, their ``__del__`` can deadlock distributed's loop runner."""
    yield
    gc.collect()


@pytest.fixture(scope="module")
def private():
    with open_client("local", n_workers=1) as client:
        yield client


def test_own_client_runs_tasks(private):
    assert private.scheduler.address.startswith("tls://127.0.0.1:")
    assert private.submit(sum, [1, 2, 3], pure=False).result() == 6


#: An attacker: another process on this machine that tries to run code on the cluster with
#: the given security (none, or TLS credentials of its own). It prints RAN only if its task
#: ran. A separate process is what the attack is, and it keeps the failed clients out of
#: this process (a failed distributed.Client collected by the garbage collector while a new
#: client starts its loop can deadlock the test run).
_ATTACK = """
import sys
from pathlib import Path
from distributed import Client
from distributed.security import Security
addr, mode, flag = sys.argv[1:4]
sec = Security.temporary() if mode == "foreign" else None
try:
    c = Client(addr, timeout=3, security=sec)
    c.submit(Path(flag).write_text, "pwned", pure=False).result(timeout=10)
    print("RAN")
except Exception as e:
    print("REFUSED", type(e).__name__)
"""


def _attack(address: str, mode: str, flag) -> str:
    res = subprocess.run(
        [sys.executable, "-c", _ATTACK, address, mode, str(flag)], capture_output=True, text=True, timeout=120
    )
    return res.stdout.strip()


def test_the_attack_runs_code_on_an_open_cluster(dask_processes, tmp_path):
    """The attacker is real: on a scheduler without security (the plain ``dask scheduler``
    of item 5) its code runs."""
    flag = tmp_path / "ran"
    out = _attack(dask_processes, "none", flag)
    assert out == "RAN" and flag.read_text() == "pwned"


@pytest.mark.parametrize("mode", ["none", "foreign"])
@pytest.mark.parametrize("protocol", ["tls", "tcp"])
def test_other_clients_cannot_run_code(private, tmp_path, mode, protocol):
    """A client without credentials, or with TLS credentials of its own, over TLS or over
    plain TCP to the TLS port: refused, and no code runs. The positive control is
    test_own_client_runs_tasks (the cluster's own credentials do run tasks)."""
    flag = tmp_path / "ran"
    address = private.scheduler.address.replace("tls://", f"{protocol}://")
    out = _attack(address, mode, flag)
    assert out.startswith("REFUSED"), out
    assert not flag.exists()


def test_raw_tls_without_a_client_certificate_is_dropped(private):
    host, port = private.scheduler.address.removeprefix("tls://").rsplit(":", 1)
    ctx = ssl.create_default_context()
    ctx.check_hostname = False
    ctx.verify_mode = ssl.CERT_NONE  # the attacker accepts any server
    with socket.create_connection((host, int(port)), timeout=5) as raw:
        with pytest.raises((ssl.SSLError, ConnectionError, OSError)):
            with ctx.wrap_socket(raw) as tls:
                tls.sendall(b"\x00" * 64)
                if tls.recv(1) == b"":  # TLS 1.3 reports the refused certificate on read
                    raise ConnectionError("closed by the scheduler")


def test_no_dashboard_and_no_http_routes(private):
    sched = private.cluster.scheduler
    ports = [s.getsockname()[1] for s in sched.http_server._sockets.values()]
    assert 8787 not in ports
    for path in ("/json/identity.json", "/info/main/workers.html", "/status", "/metrics"):
        with pytest.raises(urllib.error.HTTPError) as err:
            urllib.request.urlopen(f"http://127.0.0.1:{ports[0]}{path}", timeout=5)
        assert err.value.code == 404


def test_bad_addresses_in_the_users_terms(monkeypatch, capsys):
    with pytest.raises(ClusterError, match="is not 'local', 'none' or an address"):
        with open_client("tcp//nohost"):
            pass
    with socket.socket() as s:  # a port where nothing listens
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT", 1.0)
    with pytest.raises(SystemExit) as e:
        main(["basin", "--points", "2", "--horizon", "1e-3", "--scheduler", f"tcp://127.0.0.1:{port}"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1 and len(err) < 300
    assert f"cannot reach the Dask scheduler at 'tcp://127.0.0.1:{port}'" in err


# -- item 5: separate scheduler and worker processes ----------------------------------


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def dask_processes():
    """``dask scheduler`` and one ``dask worker`` on 127.0.0.1, stopped afterwards."""
    from distributed import Client

    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    quiet = {"stdout": subprocess.DEVNULL, "stderr": subprocess.DEVNULL}
    procs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "distributed.cli.dask_scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--no-dashboard",
            ],
            **quiet,
        ),  # fmt: skip
    ]
    try:
        deadline = time.monotonic() + 30
        while True:  # wait for the scheduler to listen before starting the worker
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if time.monotonic() > deadline or procs[0].poll() is not None:
                    pytest.fail("dask scheduler did not start")
                time.sleep(0.1)
        procs.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "distributed.cli.dask_worker",
                    addr,
                    "--nthreads",
                    "1",
                    "--nworkers",
                    "1",
                    "--host",
                    "127.0.0.1",
                    "--no-dashboard",
                    "--no-nanny",
                ],
                **quiet,
            )  # fmt: skip
        )
        with Client(addr, timeout=10) as c:
            c.wait_for_workers(1, timeout=30)
        yield addr
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


BASIN = ["basin", "--points", "4", "--spins", "1000,-1000", "--horizon", "0.04", "--step", "1e-4",
         "--tol", "1e-3", "--saddle-radius", "0.05", "--chunk", "8", "--json"]  # fmt: skip
SWEEP = """
analysis = "convergence"
chunk_points = 1
[parameters]
"gains.gamma" = [400.0, 500.0]
[flow]
horizon = 0.04
step = 1e-4
tol = 1e-3
saddle_radius = 0.05
chunk_size = 8
[convergence]
points = 4
spins = [1000.0, -1000.0]
"""


def _run(args, capsys) -> dict:
    main(args)
    return json.loads(capsys.readouterr().out)


def test_basin_and_sweep_on_separate_processes_match_in_process(dask_processes, tmp_path, capsys):
    remote = _run([*BASIN, "--scheduler", dask_processes], capsys)
    here = _run([*BASIN, "--scheduler", "none"], capsys)
    # the same compiled kernel on the same CPU: equal to the last bit
    for key in ("fraction_converged", "fraction_near_saddle", "steps", "psi0_statistics"):
        assert remote[key] == here[key], key
    spec = tmp_path / "spec.toml"
    spec.write_text(SWEEP)
    a = _run(["sweep", str(spec), "--scheduler", dask_processes, "--out", str(tmp_path / "a"), "--json"],
             capsys)  # fmt: skip
    b = _run(["sweep", str(spec), "--scheduler", "none", "--out", str(tmp_path / "b"), "--json"], capsys)
    assert a["computed_chunks"] == b["computed_chunks"] == 2
    assert a["results"] == b["results"] and a["fraction_converged"] == b["fraction_converged"]


CAMPAIGN = """
[campaign]
samples = 4
seed = 3
chunk_samples = 2
duration = 0.02
steps_per_sample = 10
[implementation]
sample_rate = 4000.0
[sensors]
gyro_noise_density = 1e-3
[dispersions]
"plant.inertia_moments" = { distribution = "normal", std = 0.02, apply = "relative" }
[specification]
max_torque = 1.0
"""


def test_montecarlo_on_separate_processes_matches_in_process(dask_processes, tmp_path, capsys):
    """A campaign's chunks computed by a worker process equal those computed here, noise
    included (each sample's seeds come from the campaign seed and its index alone)."""
    f = tmp_path / "camp.toml"
    f.write_text(CAMPAIGN)
    a = _run(["montecarlo", "--scenario", str(f), "--scheduler", dask_processes, "--out", str(tmp_path / "a"),
              "--json"], capsys)  # fmt: skip
    b = _run(["montecarlo", "--scenario", str(f), "--out", str(tmp_path / "b"), "--json"], capsys)
    assert a["computed_chunks"] == b["computed_chunks"] == 2
    for key in ("probability_meeting_spec", "confidence_interval", "pass_rates", "metrics", "worst"):
        assert a[key] == b[key], key
