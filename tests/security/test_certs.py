"""scripts/make_certs.sh: a CA, one certificate per host with CN and addresses, idempotent."""

import os
import stat
import subprocess

import pytest

from runtime.config import DEPLOY_DIR

from messages.topics import HOSTS


def _x509(path, *args: str) -> str:
    return subprocess.run(["openssl", "x509", "-in", str(path), "-noout", *args], capture_output=True,
                          text=True, check=True).stdout


def _verify(ca, cert) -> bool:
    return subprocess.run(["openssl", "verify", "-CAfile", str(ca), str(cert)],
                          capture_output=True).returncode == 0


def _snapshot(out):
    return {p.name: p.read_bytes() for p in sorted(out.iterdir())}


def test_makes_a_ca_and_one_certificate_per_host(cert_dirs):
    good = cert_dirs["good"]
    assert sorted(p.name for p in good.iterdir()) == sorted(
        ["ca.pem", "ca.key"] + [f"{h}.{ext}" for h in HOSTS for ext in ("pem", "key")])
    for host in HOSTS:
        pem = good / f"{host}.pem"
        assert f"CN = {host}" in _x509(pem, "-subject")
        assert "IP Address:127.0.0.1, DNS:localhost" in _x509(pem, "-ext", "subjectAltName")
        usage = _x509(pem, "-ext", "extendedKeyUsage")
        assert "TLS Web Server Authentication" in usage and "TLS Web Client Authentication" in usage
        assert _verify(good / "ca.pem", pem)
        assert not _verify(cert_dirs["foreign"] / "ca.pem", pem), "two runs share a CA"
        assert stat.S_IMODE((good / f"{host}.key").stat().st_mode) == 0o600


def test_rerun_keeps_everything_and_new_addresses_remake_only_their_hosts(tmp_path, make_certs):
    assert make_certs(tmp_path).returncode == 0
    first = _snapshot(tmp_path)
    again = make_certs(tmp_path)
    assert again.returncode == 0 and again.stdout.count("kept") == len(HOSTS)
    assert _snapshot(tmp_path) == first
    env = {**os.environ, "HCNAV_ADDR_PLANNING_HOST": "10.10.0.3"}
    done = make_certs(tmp_path, "robot_host=10.10.0.1,robot.lab", env=env)
    assert done.returncode == 0, done.stderr
    after = _snapshot(tmp_path)
    changed = {name for name in first if first[name] != after[name]}
    assert changed == {"robot_host.pem", "robot_host.key", "planning_host.pem", "planning_host.key"}
    assert "IP Address:10.10.0.1, DNS:robot.lab" in _x509(tmp_path / "robot_host.pem", "-ext",
                                                         "subjectAltName")
    assert "IP Address:10.10.0.3" in _x509(tmp_path / "planning_host.pem", "-ext", "subjectAltName")
    assert _verify(tmp_path / "ca.pem", tmp_path / "robot_host.pem")


@pytest.mark.parametrize("args,message", [
    (["nuc3=10.0.0.1"], "unknown host 'nuc3'"),
    (["robot_host=10.0.0.1;rm"], "bad address"),
    (["a"], "unexpected argument 'a'"),
])
def test_bad_arguments_exit_2_with_a_message(tmp_path, make_certs, args, message):
    done = make_certs(tmp_path / "out", *args)
    assert done.returncode == 2 and message in done.stderr


def test_missing_openssl_is_reported(tmp_path):
    script = DEPLOY_DIR.parent / "scripts" / "make_certs.sh"
    done = subprocess.run(["/bin/bash", str(script), str(tmp_path)], capture_output=True, text=True,
                          env={"PATH": str(tmp_path)})
    assert done.returncode == 2 and "openssl not found" in done.stderr
