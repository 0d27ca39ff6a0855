"""The import graph runs one way: wire and runtime at the bottom, hosts above, tools on top.

Every import of a first-party package (top-level folders with an ``__init__.py``), at module level
or inside a function, must be allowed by ``ALLOWED`` (docs/ARCHITECTURE.md). A new package must be
placed in the table before it can import or be imported.
"""

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

SHARED_BELOW_HOSTS = {"messages", "runtime", "closed_loop_data", "simworld"}
ALLOWED = {
    "messages": set(),
    "closed_loop_data": set(),
    "runtime": {"messages"},
    "simworld": {"messages"},
    "robot_host": SHARED_BELOW_HOSTS,
    "perception_host": SHARED_BELOW_HOSTS,
    "planning_host": SHARED_BELOW_HOSTS,
    "ros2_gateway": {"messages", "runtime"},
    "hcnav": None,  # the operator tools may import anything
}


def first_party() -> set[str]:
    return {p.parent.name for p in REPO.glob("*/__init__.py")}


def imports_of(package: str, known: set[str], repo: Path = REPO) -> list[tuple[str, str, int]]:
    found = []
    for path in sorted((repo / package).rglob("*.py")):
        tree = ast.parse(path.read_text(), filename=str(path))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top in known and top != package:
                    found.append((top, str(path.relative_to(repo)), node.lineno))
    return found


def test_every_first_party_package_has_a_place_in_the_layers():
    assert first_party() <= set(ALLOWED), f"place {sorted(first_party() - set(ALLOWED))} in ALLOWED"


@pytest.mark.parametrize("package", sorted(p for p, allowed in ALLOWED.items() if allowed is not None))
def test_no_import_runs_back_up(package):
    if not (REPO / package).is_dir():
        pytest.skip(f"{package} is not in this checkout")
    bad = [f"{where}:{line} imports {top}" for top, where, line in imports_of(package, first_party())
           if top not in ALLOWED[package]]
    assert not bad, "\n".join(bad)


def test_the_check_sees_a_forbidden_import(tmp_path):
    # the checker itself: a host importing another host is reported
    pkg = tmp_path / "planning_host"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "x.py").write_text("def f():\n    from robot_host.controller import WalkingController\n")
    assert imports_of("planning_host", {"robot_host", "planning_host"}, tmp_path) == [("robot_host", "planning_host/x.py", 2)]
