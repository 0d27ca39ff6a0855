"""The access-control policy as data, the shipped secure configs, and certificate-path handling."""

import functools
import importlib.util
import json

import pytest
import zenoh

import runtime.secure as sec
from runtime.config import DEPLOY_DIR, ConfigError, load_host_config
from messages.topics import HOSTS, TOPICS

LAYOUTS = ("loopback", "lab")


@functools.cache
def _generator():
    spec = importlib.util.spec_from_file_location("secure_generate", sec.SECURE_DIR / "generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _put_in(acl: dict, host: str) -> list[str]:
    rules = {r["id"]: r for r in acl["rules"]}
    policy = next(p for p in acl["policies"] if p["subjects"] == [host])
    return [k for rid in policy["rules"] for k in rules[rid]["key_exprs"]
            if rules[rid]["messages"] == ["put"] and rules[rid]["flows"] == ["ingress"]]


@pytest.mark.parametrize("key,owners", [
    ("hcnav/*/control/cmd", {"planning_host"}),
    ("hcnav/*/nav/global_path", {"planning_host"}),
    ("hcnav/*/nav/local_plan", {"planning_host"}),
    ("hcnav/*/nav/reactive_plan", {"planning_host"}),
    ("hcnav/*/state/odom", {"robot_host"}),
    ("hcnav/*/state/robot", {"robot_host"}),
    ("hcnav/*/sensors/depth", {"robot_host"}),
    ("hcnav/*/clock", {"robot_host"}),
    ("hcnav/*/map/grid", {"perception_host"}),
    ("hcnav/*/map/voxels", {"perception_host"}),
    ("hcnav/*/nav/goal", {"operator", "ros2_gateway"}),
    ("hcnav/*/events", set(HOSTS)),
])
def test_each_key_may_be_put_only_by_its_owner(key, owners):
    acl = sec.access_control()
    assert {h for h in HOSTS if key in _put_in(acl, h)} == owners


def test_health_and_liveliness_only_under_own_name():
    acl = sec.access_control()
    rules = {r["id"]: r for r in acl["rules"]}
    for host in HOSTS:
        assert [k for k in _put_in(acl, host) if "/health/" in k] == [f"hcnav/*/health/{host}"]
        assert rules[f"{host}/token_in"]["key_exprs"] == [f"hcnav/*/alive/{host}"]
    assert acl["default_permission"] == "deny" and acl["enabled"] is True
    assert [s["cert_common_names"] for s in acl["subjects"]] == [[h] for h in HOSTS]


def test_subscription_rights_follow_the_table():
    assert "hcnav/*/control/cmd" in sec.subscribe_keys("robot_host")
    assert "hcnav/*/control/cmd" not in sec.subscribe_keys("perception_host")
    assert "hcnav/*/sensors/depth" not in sec.subscribe_keys("planning_host")
    assert sec.subscribe_keys("operator") == ["hcnav/*/**"]
    assert set(sec.SUBSCRIBERS) == set(TOPICS)


def test_topic_without_subscriber_entry_is_an_error(monkeypatch):
    table = dict(sec.SUBSCRIBERS)
    del table["map/grid"]
    monkeypatch.setattr(sec, "SUBSCRIBERS", table)
    with pytest.raises(ConfigError, match="map/grid"):
        sec.access_control()


def test_unknown_host_is_refused():
    with pytest.raises(ValueError, match="'nuc3'"):
        sec.publish_keys("nuc3")
    with pytest.raises(ValueError, match="'mars'"):
        sec.secure_config_path("robot_host", "mars")


@pytest.mark.parametrize("layout", LAYOUTS)
@pytest.mark.parametrize("host", HOSTS)
def test_shipped_file_is_current_and_loads(layout, host, cert_dirs):
    path = sec.secure_config_path(host, layout)
    assert path.read_text() == _generator().render(host, layout), \
        "stale: run .venv/bin/python deploy/secure/generate.py"
    config = load_host_config(path)
    plain = load_host_config(DEPLOY_DIR / layout / f"{host}.json5")
    assert (config.host, config.robot, config.clock, config.params) == \
        (plain.host, plain.robot, plain.clock, plain.params)
    z = config.zenoh
    for side in ("listen", "connect"):
        assert z[side]["endpoints"] == [e.replace("tcp/", "tls/") for e in plain.zenoh[side]["endpoints"]]
    link = z["transport"]["link"]
    assert link["protocols"] == ["tls"] and link["tx"] == plain.zenoh["transport"]["link"]["tx"]
    assert link["tls"]["enable_mtls"] is True and link["tls"]["verify_name_on_connect"] is True
    assert z["access_control"] == sec.access_control()
    resolved = sec.with_certificates(config, cert_dirs["good"])
    assert sec.cert_paths(resolved.zenoh) == [str(cert_dirs["good"] / n) for n in
                                              ("ca.pem", f"{host}.key", f"{host}.pem", f"{host}.key",
                                               f"{host}.pem")]
    zenoh.Config.from_json5(json.dumps(resolved.zenoh))  # Zenoh refuses unknown keys and values


def test_expand_cert_paths_replaces_placeholder_without_mutating():
    z = sec.secure_zenoh({"listen": {"endpoints": ["tcp/127.0.0.1:7447"]}}, "robot_host")
    before = json.dumps(z)
    out = sec.expand_cert_paths(z, "/etc/hcnav/certs")
    assert json.dumps(z) == before
    assert out["transport"]["link"]["tls"]["root_ca_certificate"] == "/etc/hcnav/certs/ca.pem"
    assert out["transport"]["link"]["tls"]["connect_private_key"] == "/etc/hcnav/certs/robot_host.key"
    assert out["listen"]["endpoints"] == ["tls/127.0.0.1:7447"]


def test_cert_dir_from_argument_then_environment_then_default(monkeypatch, tmp_path):
    monkeypatch.delenv(sec.CERT_DIR_ENV, raising=False)
    assert sec.resolve_cert_dir() == sec.DEFAULT_CERT_DIR
    monkeypatch.setenv(sec.CERT_DIR_ENV, str(tmp_path))
    assert sec.resolve_cert_dir() == tmp_path
    assert sec.resolve_cert_dir("/x") == sec.Path("/x")


def test_missing_certificate_is_a_config_error_naming_the_file(tmp_path):
    config = load_host_config(sec.secure_config_path("planning_host"))
    with pytest.raises(ConfigError, match=f"{tmp_path}/ca.pem not found"):
        sec.with_certificates(config, tmp_path)


def test_plain_config_passes_unchanged():
    plain = load_host_config(DEPLOY_DIR / "loopback" / "robot_host.json5")
    assert sec.with_certificates(plain, "/nonexistent") is plain


def test_only_tcp_or_tls_endpoints_become_tls():
    assert sec.tls_endpoints(["tcp/10.10.0.1:7447", "tls/h:1"]) == ["tls/10.10.0.1:7447", "tls/h:1"]
    with pytest.raises(ConfigError, match="udp/10.10.0.1:7447"):
        sec.tls_endpoints(["udp/10.10.0.1:7447"])


def test_secure_loopback_config_moves_ports(cert_dirs):
    config = sec.secure_loopback_config("perception_host", 30000, cert_dirs["good"])
    assert config.zenoh["listen"]["endpoints"] == ["tls/127.0.0.1:30001"]
    assert config.zenoh["connect"]["endpoints"] == ["tls/127.0.0.1:30000", "tls/127.0.0.1:30002"]
