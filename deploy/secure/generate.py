"""Write deploy/secure/{loopback,lab}/<host>.json5 from the plain configs and runtime.secure's policy.

    .venv/bin/python deploy/secure/generate.py          # rewrite the files
    .venv/bin/python deploy/secure/generate.py --check  # exit 1 if a file is out of date

Each secure file is the plain file of the same layout (deploy/loopback, deploy/lab) with TLS-only
endpoints, mutual TLS and the access-control list added. tests/security checks that the shipped
files equal what this writes, so edit the policy in runtime/secure.py and re-run this.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from runtime.config import DEPLOY_DIR, load_host_config
from runtime.secure import CERT_DIR_PLACEHOLDER, secure_config_path, secure_zenoh
from messages.topics import HOSTS

LAYOUTS = {"loopback": "all hosts on one machine, loopback only",
           "lab": "template for the three-computer robot (edit the addresses)"}
WIDTH = 104


def _render(value: object, indent: int) -> str:
    flat = json.dumps(value)
    if not isinstance(value, (dict, list)) or len(flat) + indent <= WIDTH:
        return _unquote_keys(value) if isinstance(value, dict) else flat
    pad = " " * (indent + 2)
    if isinstance(value, list):
        items = [pad + _render(v, indent + 2) + "," for v in value]
        return "[\n" + "\n".join(items) + "\n" + " " * indent + "]"
    items = [f"{pad}{k}: {_render(v, indent + 2)}," for k, v in value.items()]
    return "{\n" + "\n".join(items) + "\n" + " " * indent + "}"


def _unquote_keys(value: dict) -> str:
    if not value:
        return "{}"
    return "{ " + ", ".join(f"{k}: {json.dumps(v) if not isinstance(v, dict) else _unquote_keys(v)}"
                            for k, v in value.items()) + " }"


def secure_document(host: str, layout: str) -> dict:
    plain = load_host_config(DEPLOY_DIR / layout / f"{host}.json5")
    return {"hcnav": {"host": plain.host, "robot": plain.robot, "clock": plain.clock},
            "zenoh": secure_zenoh(plain.zenoh, host), "params": plain.params}


def render(host: str, layout: str) -> str:
    doc = secure_document(host, layout)
    head = [
        f"// hcnav {host}: {LAYOUTS[layout]}; Zenoh over mutual TLS with access control",
        "// Written by deploy/secure/generate.py from deploy/" + layout + f"/{host}.json5 and runtime/secure.py.",
        f"// {CERT_DIR_PLACEHOLDER}: the certificate directory, filled in by runtime.secure.with_certificates",
        "// ($HCNAV_CERT_DIR, default deploy/secure/certs). See docs/security.md.",
    ]
    body = ["{"]
    for key, value in doc.items():
        body.append(f"  {key}: {_render(value, 2)},")
    body.append("}")
    return "\n".join(head + body) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check that the files are current")
    args = parser.parse_args(argv)
    stale = []
    for layout in LAYOUTS:
        for host in HOSTS:
            path: Path = secure_config_path(host, layout)
            text = render(host, layout)
            current = path.read_text() if path.is_file() else None
            if current == text:
                continue
            stale.append(path)
            if not args.check:
                path.parent.mkdir(parents=True, exist_ok=True)
                path.write_text(text)
                print(f"wrote {path}")
    if args.check and stale:
        print("out of date: " + ", ".join(str(p) for p in stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
