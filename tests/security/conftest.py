"""Certificates for the security tests, made once per session by scripts/make_certs.sh."""

import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
MAKE_CERTS = REPO / "scripts" / "make_certs.sh"


def run_make_certs(out_dir: Path, *args: str, env: dict | None = None) -> subprocess.CompletedProcess:
    """Run the certificate script; fail (not skip) when openssl is missing."""
    if shutil.which("openssl") is None:
        pytest.fail("openssl not found: the TLS/ACL tests need it to make certificates "
                    "(Debian/Ubuntu: apt-get install openssl)")
    return subprocess.run(["bash", str(MAKE_CERTS), str(out_dir), *args], capture_output=True,
                          text=True, env=env, timeout=60)


@pytest.fixture(scope="session")
def make_certs():
    """The certificate script as a function: ``make_certs(out_dir, *args, env=None)``."""
    return run_make_certs


@pytest.fixture(scope="session")
def cert_dirs(tmp_path_factory) -> dict[str, Path]:
    """``good``: the deployment's CA and host certificates; ``foreign``: the same names from another CA."""
    dirs = {}
    for name in ("good", "foreign"):
        out = tmp_path_factory.mktemp(f"certs_{name}")
        done = run_make_certs(out)
        assert done.returncode == 0, done.stderr
        dirs[name] = out
    return dirs
