"""Closed-loop data the planners plan for (docs/design.md §3-4, paper §III-C, §IV-C): loading and validation.

One JSON file per ground slope, written by the characterization tool (``hcnav characterize``)
from the simulated closed loop and loaded here. The format is specified in
``docs/closed_loop_data.md``; in short:

| field                    | meaning                                                            | unit      |
|--------------------------|--------------------------------------------------------------------|-----------|
| schema, version          | ``"hcnav.closed_loop_data"``, 1                                    | -         |
| slope_deg                | ground slope the data was measured on (+ uphill)                   | deg       |
| X_cfeas.p_cfeas          | K x 3 vertices [vx, vy, qz] of the convex feasible command set      | m/s, m/s, m |
| yaw_rate_range_radps     | [min, max] feasible yaw rate, independent of the rest              | rad/s     |
| foot_placement.A, .b     | eq. 6: [q_LL, q_LA, q_1]' = A [vx, vy, qz]' + b, A sparsity         | m, rad    |
|                          | [[a11, 0, a13], [a21, 0, a23], [0, a32, a33]]                      |           |
| vslip.m_kg, vslip.l0_m   | vSLIP mass and uncompressed leg length                              | kg, m     |
| vslip.K_coeffs           | [b0, b1, b2, b4] of K(l) = b0 + b1 l + b2 l^2 + b4 l^4               | N/m       |
| provenance               | tool version, seed, UTC date, trial counts, free-text note           | -         |

Foot placement (eq. 5) in the heading frame: the horizontal CoM -> foot offset at touchdown is
``q_LL cos(q_LA) [cos(q_1), sin(q_1)]``: q_LA is the elevation of the CoM -> foot ray measured
from the horizontal (pi/2 = foot straight below), q_1 its azimuth from the heading (+ left).

Every check failure raises :class:`ClosedLoopDataError` naming the field.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import ConvexHull, QhullError

__all__ = ["SCHEMA", "VERSION", "ClosedLoopData", "ClosedLoopDataError", "Provenance",
           "choose_slope", "closed_loop_data_path", "load_closed_loop_data", "parse_closed_loop_data",
           "robot_data_dir", "save_closed_loop_data"]

SCHEMA = "hcnav.closed_loop_data"
VERSION = 1
DATA_DIR = Path(__file__).resolve().parent / "data"  # the knee biped's sets (the default robot)
CASSIE_DATA_DIR = Path(__file__).resolve().parent / "cassie"  # Cassie's (hcnav characterize --robot cassie)
ROBOT_DATA_DIRS = {"biped": DATA_DIR, "cassie": CASSIE_DATA_DIR}
A_ZERO_ENTRIES = ((0, 1), (1, 1), (2, 0))  # eq. 6 sparsity: q_LL, q_LA ignore vy; q_1 ignores vx
_TOP_KEYS = {"schema", "version", "slope_deg", "X_cfeas", "yaw_rate_range_radps", "foot_placement",
             "vslip", "provenance"}


class ClosedLoopDataError(ValueError):
    """A closed-loop data file or object is malformed; ``field`` names the offending field."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field


@dataclasses.dataclass(frozen=True)
class Provenance:
    tool_version: str
    seed: int
    date_utc: str
    commands_tested: int
    commands_feasible: int
    note: str = ""

    def __post_init__(self) -> None:
        for name in ("tool_version", "date_utc"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ClosedLoopDataError(f"provenance.{name}", "must be a non-empty string")
        for name in ("seed", "commands_tested", "commands_feasible"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ClosedLoopDataError(f"provenance.{name}", f"must be a non-negative integer, got {v!r}")
        if self.commands_feasible > self.commands_tested:
            raise ClosedLoopDataError("provenance.commands_feasible",
                                      f"{self.commands_feasible} exceeds commands_tested {self.commands_tested}")
        if not isinstance(self.note, str):
            raise ClosedLoopDataError("provenance.note", "must be a string")


def _array(field: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ClosedLoopDataError(field, f"not a numeric array ({exc})") from None
    if arr.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, arr.shape)):
        raise ClosedLoopDataError(field, f"shape {arr.shape}, expected {tuple('K' if s is None else s for s in shape)}")
    if not np.all(np.isfinite(arr)):
        raise ClosedLoopDataError(field, "holds non-finite values")
    arr.setflags(write=False)
    return arr


def _positive(field: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise ClosedLoopDataError(field, f"must be a positive finite number, got {value!r}")
    return float(value)


@dataclasses.dataclass(frozen=True)
class ClosedLoopData:
    """Validated closed-loop data for one slope (see the module docstring)."""

    slope_deg: float
    p_cfeas: np.ndarray
    yaw_rate_range_radps: np.ndarray
    A: np.ndarray
    b: np.ndarray
    m_kg: float
    l0_m: float
    K_coeffs: np.ndarray
    provenance: Provenance

    def __post_init__(self) -> None:
        if isinstance(self.slope_deg, bool) or not isinstance(self.slope_deg, (int, float)) \
                or not math.isfinite(self.slope_deg) or abs(self.slope_deg) > 45.0:
            raise ClosedLoopDataError("slope_deg", f"must be a finite angle within +-45 deg, got {self.slope_deg!r}")
        p = _array("X_cfeas.p_cfeas", self.p_cfeas, (None, 3))
        if p.shape[0] < 4:
            raise ClosedLoopDataError("X_cfeas.p_cfeas", f"needs at least 4 vertices, got {p.shape[0]}")
        if np.any(p[:, 2] <= 0.0) or np.any(p[:, 2] > 2.0):
            raise ClosedLoopDataError("X_cfeas.p_cfeas", "walking heights qz must lie in (0, 2] m")
        try:
            hull = ConvexHull(p)
        except QhullError:
            raise ClosedLoopDataError("X_cfeas.p_cfeas", "vertices are degenerate (coplanar or repeated)") from None
        if hull.volume < 1e-6:
            raise ClosedLoopDataError("X_cfeas.p_cfeas", f"hull volume {hull.volume:.3g} is degenerate")
        if len(hull.vertices) != p.shape[0]:
            inner = sorted(set(range(p.shape[0])) - set(hull.vertices.tolist()))
            raise ClosedLoopDataError("X_cfeas.p_cfeas", f"not in convex position: rows {inner} are not vertices")
        qz_mid = 0.5 * (p[:, 2].min() + p[:, 2].max())
        if not _inside(hull.equations, np.array([[0.0, 0.0, qz_mid]]))[0]:
            raise ClosedLoopDataError("X_cfeas.p_cfeas", f"does not contain standing in place [0, 0, {qz_mid:.3f}]")
        yaw = _array("yaw_rate_range_radps", self.yaw_rate_range_radps, (2,))
        if not yaw[0] < 0.0 < yaw[1]:
            raise ClosedLoopDataError("yaw_rate_range_radps", f"must satisfy min < 0 < max, got {yaw.tolist()}")
        a_mat = _array("foot_placement.A", self.A, (3, 3))
        for r, c in A_ZERO_ENTRIES:
            if a_mat[r, c] != 0.0:
                raise ClosedLoopDataError("foot_placement.A",
                                          f"entry ({r + 1},{c + 1}) must be 0 (eq. 6 sparsity), got {a_mat[r, c]!r}")
        b_vec = _array("foot_placement.b", self.b, (3,))
        m = _positive("vslip.m_kg", self.m_kg)
        l0 = _positive("vslip.l0_m", self.l0_m)
        if l0 <= p[:, 2].max():
            raise ClosedLoopDataError("vslip.l0_m", f"{l0} m must exceed the highest walking height {p[:, 2].max()} m")
        k = _array("vslip.K_coeffs", self.K_coeffs, (4,))
        ls = np.linspace(0.5 * l0, l0, 51)
        if np.any(_stiffness(k, ls) <= 0.0):
            raise ClosedLoopDataError("vslip.K_coeffs", "K(l) must be positive on [0.5 l0, l0]")
        if not isinstance(self.provenance, Provenance):
            raise ClosedLoopDataError("provenance", f"must be a Provenance, got {type(self.provenance).__name__}")
        object.__setattr__(self, "slope_deg", float(self.slope_deg))
        for name, value in (("p_cfeas", p), ("yaw_rate_range_radps", yaw), ("A", a_mat), ("b", b_vec),
                            ("K_coeffs", k)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "m_kg", m)
        object.__setattr__(self, "l0_m", l0)
        object.__setattr__(self, "_hull_equations", hull.equations.copy())

    def contains(self, p: np.ndarray, tol: float = 1e-9) -> np.ndarray:
        """Whether each gait parameter row [vx, vy, qz] (heading frame) lies in X_cfeas."""
        pts = np.atleast_2d(np.asarray(p, dtype=np.float64))
        return _inside(self._hull_equations, pts, tol)  # type: ignore[attr-defined]

    def stiffness(self, l_m: np.ndarray) -> np.ndarray:
        """K(l) (N/m) for leg lengths ``l_m``."""
        return _stiffness(self.K_coeffs, np.asarray(l_m, dtype=np.float64))

    def to_json_dict(self) -> dict[str, Any]:
        pv = self.provenance
        return {
            "schema": SCHEMA, "version": VERSION, "slope_deg": self.slope_deg,
            "X_cfeas": {"p_cfeas": self.p_cfeas.tolist()},
            "yaw_rate_range_radps": self.yaw_rate_range_radps.tolist(),
            "foot_placement": {"A": self.A.tolist(), "b": self.b.tolist()},
            "vslip": {"m_kg": self.m_kg, "l0_m": self.l0_m, "K_coeffs": self.K_coeffs.tolist()},
            "provenance": {"tool_version": pv.tool_version, "seed": pv.seed, "date_utc": pv.date_utc,
                           "trials": {"commands_tested": pv.commands_tested,
                                      "commands_feasible": pv.commands_feasible},
                           "note": pv.note},
        }


def _stiffness(k: np.ndarray, l_m: np.ndarray) -> np.ndarray:
    return k[0] + k[1] * l_m + k[2] * l_m ** 2 + k[3] * l_m ** 4


def _inside(equations: np.ndarray, pts: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    return np.all(pts @ equations[:, :3].T + equations[:, 3] <= tol, axis=1)


def _section(doc: dict[str, Any], key: str, keys: set[str]) -> dict[str, Any]:
    sec = doc.get(key)
    if not isinstance(sec, dict):
        raise ClosedLoopDataError(key, "missing or not an object")
    unknown, missing = set(sec) - keys, keys - set(sec) - {"note"}
    if unknown:
        raise ClosedLoopDataError(key, f"unknown keys {sorted(unknown)}")
    if missing:
        raise ClosedLoopDataError(key, f"missing keys {sorted(missing)}")
    return sec


def parse_closed_loop_data(doc: Any, expected_slope_deg: float | None = None) -> ClosedLoopData:
    """Validate a decoded JSON document (see :func:`load_closed_loop_data`)."""
    if not isinstance(doc, dict):
        raise ClosedLoopDataError("<root>", "must be a JSON object")
    unknown, missing = set(doc) - _TOP_KEYS, _TOP_KEYS - set(doc)
    if unknown:
        raise ClosedLoopDataError("<root>", f"unknown keys {sorted(unknown)}")
    if missing:
        raise ClosedLoopDataError(sorted(missing)[0], "missing")
    if doc["schema"] != SCHEMA:
        raise ClosedLoopDataError("schema", f"expected {SCHEMA!r}, got {doc['schema']!r}")
    if isinstance(doc["version"], bool) or doc["version"] != VERSION:
        raise ClosedLoopDataError("version", f"expected {VERSION}, got {doc['version']!r}")
    cfeas = _section(doc, "X_cfeas", {"p_cfeas"})
    foot = _section(doc, "foot_placement", {"A", "b"})
    vslip = _section(doc, "vslip", {"m_kg", "l0_m", "K_coeffs"})
    prov = _section(doc, "provenance", {"tool_version", "seed", "date_utc", "trials", "note"})
    trials = prov["trials"]
    if not isinstance(trials, dict) or set(trials) != {"commands_tested", "commands_feasible"}:
        raise ClosedLoopDataError("provenance.trials", "must hold exactly commands_tested and commands_feasible")
    data = ClosedLoopData(
        slope_deg=doc["slope_deg"], p_cfeas=cfeas["p_cfeas"], yaw_rate_range_radps=doc["yaw_rate_range_radps"],
        A=foot["A"], b=foot["b"], m_kg=vslip["m_kg"], l0_m=vslip["l0_m"], K_coeffs=vslip["K_coeffs"],
        provenance=Provenance(prov["tool_version"], prov["seed"], prov["date_utc"], trials["commands_tested"],
                              trials["commands_feasible"], prov.get("note", "")))
    if expected_slope_deg is not None and abs(data.slope_deg - expected_slope_deg) > 1e-6:
        raise ClosedLoopDataError("slope_deg", f"file is for {data.slope_deg} deg, expected {expected_slope_deg} deg")
    return data


def load_closed_loop_data(path: str | Path, expected_slope_deg: float | None = None) -> ClosedLoopData:
    """Load and validate a closed-loop data file; raises :class:`ClosedLoopDataError`."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ClosedLoopDataError("<file>", f"cannot read {path}: {exc}") from None
    try:
        doc = json.loads(text, parse_constant=lambda c: math.nan)
    except json.JSONDecodeError as exc:
        raise ClosedLoopDataError("<file>", f"{path} is not valid JSON: {exc}") from None
    return parse_closed_loop_data(doc, expected_slope_deg)


def save_closed_loop_data(data: ClosedLoopData, path: str | Path) -> None:
    """Write ``data`` in the versioned JSON format."""
    text = json.dumps(data.to_json_dict(), indent=2)
    # one line per innermost numeric list, so vertex tables stay readable
    text = re.sub(r"\[\s*([-+0-9.eE,\s]+?)\s*\]", lambda m: "[" + ", ".join(m.group(1).split()).replace(",,", ",") + "]", text)
    Path(path).write_text(text + "\n", encoding="utf-8")


def robot_data_dir(robot: str) -> Path:
    """The folder of ``robot``'s measured sets (``ROBOT_DATA_DIRS``): each robot plans on its own."""
    if robot not in ROBOT_DATA_DIRS:
        raise ValueError(f"no closed-loop data for robot {robot!r} (known: {', '.join(ROBOT_DATA_DIRS)})")
    return ROBOT_DATA_DIRS[robot]


def closed_loop_data_path(slope_deg: float, data_dir: Path = DATA_DIR) -> Path:
    """Conventional file for a slope: ``closed_loop_+00.json``, ``closed_loop_+10.json``, ``closed_loop_-10.json``."""
    return data_dir / f"closed_loop_{round(slope_deg):+03d}.json"


def measured_slopes(data_dir: Path = DATA_DIR) -> list[float]:
    """The slopes (deg, ascending) that have a conventionally named file in ``data_dir``."""
    found = (re.fullmatch(r"closed_loop_([+-]\d+)\.json", p.name) for p in Path(data_dir).glob("closed_loop_*.json"))
    return sorted(float(m.group(1)) for m in found if m)


# How much flatter than the ground the controller's slope estimate can read: on an 8.3 deg
# slope it read 6.6-7.1 deg while the crouched robot walked up under an arch (047_slope, docs/worlds.md)
SLOPE_ESTIMATE_ERROR_DEG = 3.0


def _steep_enough(slopes: list[float], measured_deg: float, error_deg: float) -> float:
    """The flattest slope of ``slopes`` on the measurement's side (or 0) that is at least as steep
    as ``|measured| - error``; the steepest on that side when none is."""
    side = 1.0 if measured_deg >= 0.0 else -1.0
    same_side = [s for s in slopes if s * side >= 0.0] or slopes
    need = abs(measured_deg) - error_deg
    steep = [s for s in same_side if s * side >= need - 1e-9]
    if steep:
        return min(steep, key=lambda s: (abs(s), s))
    return max(same_side, key=lambda s: (s * side, -abs(s)))


def choose_slope(available_deg, measured_deg: float, current_deg: float | None = None,
                 hysteresis_deg: float = 0.0, estimate_error_deg: float = SLOPE_ESTIMATE_ERROR_DEG) -> float:
    """The measured slope (one of ``available_deg``) whose closed-loop data a robot on ground of
    estimated slope ``measured_deg`` walks on: the flattest one at least as steep as the estimate
    less ``estimate_error_deg`` (on the estimate's side; the steepest there when none is). So with
    data at 0 and +-10 deg, an estimate beyond +-3 deg walks on the 10 deg data: between two
    characterized slopes the steeper one's X_cfeas is the one the robot is known to keep (an 8.3 deg
    slope read as 6.6-7.1 deg stayed on the flat data, where a crouched robot may walk 0.26 m/s
    that on the slope's data is 0.17 m/s at most, and ran away). With ``current_deg`` (the slope
    in use) it keeps that slope while the estimate plus or minus ``hysteresis_deg`` still picks it,
    so an estimate hovering at a boundary does not flip the choice each cycle; otherwise it takes
    the estimate's own choice (requiring both ends to agree on the new slope, as before, skipped a
    set whose band is narrower than twice the hysteresis: 5 deg data between 0 and 10).

    Both the planning host (which data it plans on) and the robot host's command gate (which
    X_cfeas it keeps commands in) use this rule. Raises ``ValueError`` for an empty ``available_deg``
    or a non-finite number; a non-finite measurement keeps ``current_deg`` when there is one.
    """
    slopes = [float(s) for s in available_deg]
    if not slopes or not all(math.isfinite(s) for s in slopes):
        raise ValueError(f"available_deg must be finite slopes, at least one, got {available_deg!r}")
    if not (math.isfinite(hysteresis_deg) and hysteresis_deg >= 0.0):
        raise ValueError(f"hysteresis_deg must be >= 0, got {hysteresis_deg!r}")
    if not (math.isfinite(estimate_error_deg) and estimate_error_deg >= 0.0):
        raise ValueError(f"estimate_error_deg must be >= 0, got {estimate_error_deg!r}")
    if current_deg is not None and not math.isfinite(current_deg):
        raise ValueError(f"current_deg must be finite, got {current_deg!r}")
    if not math.isfinite(measured_deg):
        if current_deg is not None:
            return float(current_deg)
        raise ValueError(f"measured_deg must be finite, got {measured_deg!r}")
    chosen = _steep_enough(slopes, measured_deg, estimate_error_deg)
    if current_deg is None or chosen == current_deg:
        return chosen
    if any(_steep_enough(slopes, measured_deg + d, estimate_error_deg) == current_deg
           for d in (-hysteresis_deg, hysteresis_deg)):
        return float(current_deg)
    return chosen
