"""A host's parameters on a running node: read, change while running, and written out as a file.

A host's parameters are its params dataclass (``RobotHostParams``, ``PerceptionHostParams``,
``PlanningHostParams``): ``from_dict`` builds and validates it, as the daemon does at start-up.
Some fields are *sections*: a plain dict holding another config's fields (``mapper`` holds
``PerceptionConfig``'s); the node names them in ``param_sections = {"mapper": PerceptionConfig}``.
Keys are dotted for fields of a section (``mapper.voxel_size_m``), plain otherwise.

A node declares in ``live_params`` the keys it reads every cycle, so a changed value takes effect
on its next cycle; any other key needs a restart. A change is validated exactly as at start-up (the
params class's ``from_dict`` and ``__post_init__``, then each section's own ``from_dict``): a value
the daemon would refuse at start-up is refused with the same message, and nothing changes. An
accepted change replaces ``node.params`` (or goes through ``node.apply_params(params)`` when the
node defines it) between two of its cycles, and is announced as an ``info`` event.

On the bus, every host answers queries on :data:`PARAM_KEY` (``hcnav/{robot}/param/{host}``); the
query's payload is one JSON request, the reply one JSON object (``docs/operating.md``):

| request | reply |
|---|---|
| ``{"op": "dump"}`` | ``{"ok": true, "host": ..., "values": {...}, "live": [...]}`` |
| ``{"op": "get", "key": "mapper.voxel_size_m"}`` | ``{"ok": true, "key": ..., "value": ...}`` |
| ``{"op": "set", "key": "goal_tolerance_m", "value": 0.8}`` | ``{"ok": true, "key": ..., "value": 0.8, "previous": 0.5}`` |
| anything refused | ``{"ok": false, "error": "..."}`` |

The Zenoh callback only queues the query for the node's thread (``ZenohContext.call_soon``); the
node's thread answers it between two periodic tasks. The in-process runtime offers the same
requests as ``InProcRuntime.param(host, request)``.

Parameter files (:func:`render_json5`, ``hcnav params dump HOST``): every key with its default and
its documentation as comments. The documentation of a key is taken from where the params class
already documents it, in this order: the field's ``metadata["doc"]``; the comment on the field's
line or the comment block right above it; the comment block of another field of the class that
names it in backticks; a row of a ``| `key` | default | meaning |`` table, or a paragraph naming
the key in backticks, in the class's or its module's docstring. Daemons load a file with
``--params FILE`` (:func:`with_params_file`), merged over the config file's ``params`` section.
"""

from __future__ import annotations

import dataclasses
import difflib
import inspect
import io
import json
import math
import re
import sys
import textwrap
import tokenize
from pathlib import Path
from typing import Any, Callable, Mapping

import messages as m
from runtime.config import ConfigError, read_json5

PARAM_KEY = "hcnav/{robot}/param/{host}"
OPS = ("get", "dump", "set")
REPO_ROOT = Path(__file__).resolve().parent.parent


def param_key(robot: str, host: str = "*") -> str:
    return PARAM_KEY.format(robot=robot, host=host)


class ParamError(ValueError):
    """A parameter request refused: the message says why (and names the key)."""


# --- JSON values ---------------------------------------------------------------------------------
def _refuse_constant(name: str) -> Any:
    raise ParamError(f"{name} is not a number a parameter can take")


def parse_value(text: str) -> Any:
    """A parameter value from its JSON text (``0.8``, ``true``, ``"zero"``, ``[1, 2]``); NaN refused."""
    try:
        value = json.loads(text, parse_constant=_refuse_constant)
    except json.JSONDecodeError as exc:
        hint = f" (a string needs quotes: '\"{text}\"')" if text and text[0] not in "[{\"-0123456789" else ""
        raise ParamError(f"value {text!r} is not JSON{hint}: {exc.msg}") from None
    check_value(value, "value")
    return value


def check_value(value: Any, label: str) -> None:
    """Refuse what no parameter file could hold: NaN, infinities, non-JSON types."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ParamError(f"{label}: {value!r} is not a finite number")
    if isinstance(value, (list, tuple)):
        for i, item in enumerate(value):
            check_value(item, f"{label}[{i}]")
    elif isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str):
                raise ParamError(f"{label}: key {key!r} is not a string")
            check_value(item, f"{label}.{key}")
    elif not (value is None or isinstance(value, (bool, int, float, str))):
        raise ParamError(f"{label}: {type(value).__name__} is not a JSON value")


def jsonable(value: Any) -> Any:
    """A field value as plain JSON types: tuples as lists, dataclasses as objects."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: jsonable(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    return value


# --- the parameter tree of one host --------------------------------------------------------------
def _build_section(section_cls: type, raw: Mapping) -> Any:
    """A section's config from its dict, as the node builds it at start-up."""
    build = getattr(section_cls, "from_dict", None)
    return build(dict(raw)) if callable(build) else section_cls(**raw)


@dataclasses.dataclass(frozen=True)
class ParamTree:
    """The parameters of one host: its params class, its sections and the keys it takes live."""

    host: str
    cls: type
    sections: Mapping[str, type] = dataclasses.field(default_factory=dict)
    live: frozenset = frozenset()

    def __post_init__(self) -> None:
        names = {f.name for f in dataclasses.fields(self.cls)}
        for name in self.sections:
            if name not in names:
                raise ValueError(f"{self.host}: section {name!r} is not a field of {self.cls.__name__}")
        keys = set(self.keys())
        for key in self.live:
            if key not in keys:
                raise ValueError(f"{self.host}: live parameter {key!r} is not a parameter")

    @classmethod
    def of_node(cls, node: Any) -> "ParamTree | None":
        """The tree of a node whose ``params`` is a params dataclass with ``from_dict``; else None."""
        params = getattr(node, "params", None)
        if not (dataclasses.is_dataclass(params) and callable(getattr(type(params), "from_dict", None))):
            return None
        return cls.of_class(node.host, type(params), type(node))

    @classmethod
    def of_class(cls, host: str, params_cls: type, node_cls: type) -> "ParamTree":
        return cls(host, params_cls, dict(getattr(node_cls, "param_sections", {})),
                   frozenset(getattr(node_cls, "live_params", frozenset())))

    def defaults(self) -> Any:
        return self.cls.from_dict({})

    def keys(self) -> list[str]:
        return list(self.flat(self.defaults()))

    def flat(self, params: Any) -> dict:
        """Every parameter by its dotted key (a section's fields as ``section.field``)."""
        out: dict[str, Any] = {}
        for key, value in self.values(params).items():
            if key in self.sections:
                out.update({f"{key}.{k}": v for k, v in value.items()})
            else:
                out[key] = value
        return out

    def values(self, params: Any) -> dict:
        """Every parameter's current value; sections as nested objects with every field."""
        out = {}
        for f in dataclasses.fields(self.cls):
            value = getattr(params, f.name)
            if f.name in self.sections:
                value = _build_section(self.sections[f.name], value)
            out[f.name] = jsonable(value)
        return out

    def get(self, params: Any, key: str) -> Any:
        flat = self.flat(params)
        if key in flat:
            return flat[key]
        if key in self.sections:
            return self.values(params)[key]
        raise ParamError(self._unknown(key))

    def build(self, raw: Mapping) -> Any:
        """Params from a raw mapping, validated as at start-up (sections too)."""
        params = self.cls.from_dict(dict(raw))
        for name, section_cls in self.sections.items():
            section = getattr(params, name)
            if not isinstance(section, Mapping):
                raise ParamError(f"{self.host} params: {name} must be an object, got {section!r}")
            _build_section(section_cls, section)
        return params

    def with_value(self, params: Any, key: str, value: Any) -> Any:
        """``params`` with ``key`` set to ``value``: refused (ParamError) unless live and valid."""
        keys = set(self.keys())
        if key not in keys:
            raise ParamError(self._unknown(key))
        if key not in self.live:
            live = ", ".join(sorted(self.live)) or "none"
            raise ParamError(f"{self.host}: {key} needs a restart (live on this host: {live})")
        check_value(value, key)
        raw = {f.name: getattr(params, f.name) for f in dataclasses.fields(self.cls)}
        section, _, field_name = key.partition(".")
        if field_name:
            raw[section] = {**raw[section], field_name: value}
        else:
            raw[key] = tuple(value) if isinstance(value, list) else value
        try:
            return self.build(raw)
        except (TypeError, ValueError) as exc:
            raise ParamError(str(exc)) from None

    def _unknown(self, key: str) -> str:
        keys = self.keys()
        near = [k for k in keys if k.split(".")[-1] == key.split(".")[-1] or k.startswith(key + ".")]
        near += [k for k in difflib.get_close_matches(key, keys, n=3, cutoff=0.75) if k not in near]
        hint = f"; did you mean {', '.join(near[:4])}?" if near else f" (hcnav param dump {self.host} lists them)"
        return f"{self.host}: unknown parameter {key!r}{hint}"


# --- the service a running node offers -----------------------------------------------------------
class ParamService:
    """Answers parameter requests for one node; runs on the node's thread (never concurrently)."""

    def __init__(self, node: Any, tree: ParamTree, ctx: Any = None) -> None:
        self.node = node
        self.tree = tree
        self.ctx = ctx

    @classmethod
    def for_node(cls, node: Any, ctx: Any = None) -> "ParamService | None":
        tree = ParamTree.of_node(node)
        return None if tree is None else cls(node, tree, ctx)

    def handle(self, request: Any) -> dict:
        try:
            return {"ok": True, "host": self.tree.host, **self._handle(request)}
        except ParamError as exc:
            return {"ok": False, "host": self.tree.host, "error": str(exc)}
        except Exception as exc:  # a bug here must not take the host down; the operator hears of it
            if self.ctx is not None:
                self.ctx.log.exception("parameter request %r failed", request)
            return {"ok": False, "host": self.tree.host, "error": f"internal error: {exc!r}"}

    def handle_bytes(self, payload: bytes) -> bytes:
        try:
            request = json.loads(payload.decode("utf-8"), parse_constant=_refuse_constant)
        except ParamError as exc:
            reply = {"ok": False, "host": self.tree.host, "error": str(exc)}
        except (UnicodeDecodeError, json.JSONDecodeError) as exc:
            reply = {"ok": False, "host": self.tree.host, "error": f"request is not JSON: {exc}"}
        else:
            reply = self.handle(request)
        return json.dumps(reply).encode("utf-8")

    def _handle(self, request: Any) -> dict:
        if not isinstance(request, dict) or request.get("op") not in OPS:
            raise ParamError(f"a request is an object with op one of {OPS}, got {request!r}")
        op, params = request["op"], self.node.params
        if op == "dump":
            return {"values": self.tree.values(params), "live": sorted(self.tree.live)}
        key = request.get("key")
        if not isinstance(key, str) or not key:
            raise ParamError(f"op {op} needs a key (a parameter name), got {key!r}")
        if op == "get":
            return {"key": key, "value": self.tree.get(params, key)}
        if "value" not in request:
            raise ParamError("op set needs a value")
        previous = self.tree.get(params, key)
        new = self.tree.with_value(params, key, request["value"])
        apply: Callable[[Any], None] | None = getattr(self.node, "apply_params", None)
        if callable(apply):
            apply(new)
        else:
            self.node.params = new
        value = self.tree.get(new, key)
        if self.ctx is not None:
            self.ctx.log.info("parameter %s set to %r (was %r)", key, value, previous)
            self.ctx.event(m.EventKind.INFO, m.Severity.INFO,
                           f"parameter {key} set to {json.dumps(value)} (was {json.dumps(previous)})")
        return {"key": key, "value": value, "previous": previous}


def answer_query(query: Any, service: ParamService) -> None:
    """Reply to a Zenoh query (on the node's thread) and finalise it."""
    try:
        payload = query.payload.to_bytes() if query.payload is not None else b""
        query.reply(query.key_expr, service.handle_bytes(payload))
    finally:
        query.drop()


# --- parameter files -----------------------------------------------------------------------------
def load_params_file(path: str | Path) -> dict:
    """A parameter file (JSON5 object); non-finite numbers are refused, naming the key."""
    path = Path(path)
    try:
        raw = read_json5(path)
    except ConfigError as exc:
        raise ParamError(str(exc)) from None
    if not isinstance(raw, dict):
        raise ParamError(f"{path}: a parameter file is one object, got {type(raw).__name__}")
    try:
        check_value(raw, "params")
    except ParamError as exc:
        raise ParamError(f"{path}: {exc}") from None
    return raw


def merge(base: Mapping, over: Mapping) -> dict:
    """``over`` merged into ``base``: objects on both sides merge key by key, anything else replaces."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def with_params_file(config: Any, path: str | Path) -> Any:
    """A host config with the file's parameters merged over its ``params`` section."""
    return dataclasses.replace(config, params=merge(config.params, load_params_file(path)))


def field_docs(cls: type) -> dict[str, str]:
    """Each field's documentation, from where the class already documents it (module docstring).

    A text that documents several keys (a comment block or a paragraph naming them) is written out
    in full at the first of them; the others say where."""
    names = [f.name for f in dataclasses.fields(cls)]
    docs = {f.name: f.metadata["doc"] for f in dataclasses.fields(cls) if f.metadata.get("doc")}
    own, blocks = _source_comments(cls, names)
    module = sys.modules.get(cls.__module__)
    tables = [_docstring_rows(inspect.getdoc(cls) or ""), _docstring_rows((module.__doc__ or "") if module else "")]
    for name in names:
        if name not in docs and name in own:
            docs[name] = own[name]
    for table, _ in tables:
        for name in names:
            if name not in docs and name in table:
                docs[name] = table[name]
    first_of: dict[str, str] = {text: name for name, text in reversed(list(docs.items()))}
    texts = blocks + [p for _, paragraphs in tables for p in paragraphs if len(p) <= 1000]
    for name in names:
        if name in docs:
            continue
        text = next((t for t in texts if re.search(rf"`{re.escape(name)}`", t)), None)
        if text is None:
            continue
        if text in first_of:
            docs[name] = f"see {first_of[text]}"
        else:
            docs[name], first_of[text] = text, name
    return docs


def _source_comments(cls: type, names: list[str]) -> tuple[dict[str, str], list[str]]:
    """Comments of the class body: per field (same line, else the block right above), all blocks."""
    try:
        source = textwrap.dedent(inspect.getsource(cls))
    except (OSError, TypeError):
        return {}, []
    comments: dict[int, str] = {}
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string.lstrip("#").strip()
    lines = source.splitlines()
    own: dict[str, str] = {}
    blocks: list[str] = []
    block: list[str] = []
    field_re = re.compile(r"^    (\w+)\s*:")
    for number, line in enumerate(lines, start=1):
        stripped = line.strip()
        if stripped.startswith("#"):
            block.append(comments.get(number, stripped.lstrip("#").strip()))
            continue
        match = field_re.match(line)
        if match and match.group(1) in names:
            name = match.group(1)
            if number in comments:
                own[name] = comments[number]
            elif block:
                own[name] = " ".join(block)
        if block:
            blocks.append(" ".join(block))
        block = []
        if re.match(r"^    (def |@)", line):
            break
    return own, blocks


def _docstring_rows(text: str) -> tuple[dict[str, str], list[str]]:
    """``| `a`, `b` | default | meaning |`` rows (name -> meaning) and the prose paragraphs."""
    table: dict[str, str] = {}
    paragraphs: list[str] = []
    for para in re.split(r"\n\s*\n", text):
        rows = [ln for ln in para.splitlines() if ln.strip().startswith("|")]
        if not rows:
            paragraphs.append(" ".join(para.split()))
            continue
        for row in rows:
            cells = [c.strip() for c in row.strip().strip("|").split("|")]
            if len(cells) < 2:
                continue
            if re.fullmatch(r"`\w+`(\s*,\s*`\w+`)*", cells[0]):
                for name in re.findall(r"`(\w+)`", cells[0]):
                    table.setdefault(name, cells[-1])
    return table, paragraphs


def _comment(text: str, indent: str, width: int = 100) -> list[str]:
    return [f"{indent}// {line}" for line in textwrap.wrap(text, max(40, width - len(indent) - 3))]


def _machine_path(value: Any) -> bool:
    """An absolute path into this checkout: a default that differs between installations."""
    return isinstance(value, str) and value.startswith(str(REPO_ROOT) + "/")


def render_json5(tree: ParamTree, command: str) -> str:
    """Every parameter of ``tree``'s host with its default, documented key by key (JSON5)."""
    defaults = tree.values(tree.defaults())
    docs = field_docs(tree.cls)
    out = [f"// hcnav {tree.host} parameters: every key with its default. Written by `{command}`;",
           f"// load with `python -m {tree.host} --params FILE` (merged over the config file's params section).",
           f"// \"live\": `hcnav param set {tree.host} KEY VALUE` changes it on the running host; other keys",
           "// need a restart. Documentation: docs/operating.md (parameters).", "{"]

    def entry(name: str, value: Any, doc: str | None, live: bool, indent: str) -> None:
        note = " (live)" if live else ""
        out.extend(_comment((doc or "(not documented in the params class)") + note, indent))
        if _machine_path(value):
            rel = Path(value).relative_to(REPO_ROOT)
            out.append(f"{indent}// {name}: \"{rel}\" under this installation (the default; set to use other data)")
        else:
            out.append(f"{indent}{name}: {json.dumps(value)},")

    for f in dataclasses.fields(tree.cls):
        if f.name in tree.sections:
            section_cls = tree.sections[f.name]
            section_docs = field_docs(section_cls)
            out.extend(_comment(f"{docs.get(f.name, f.name)} ({section_cls.__name__})", "  "))
            out.append(f"  {f.name}: {{")
            for key, value in defaults[f.name].items():
                entry(key, value, section_docs.get(key), f"{f.name}.{key}" in tree.live, "    ")
            out.append("  },")
        else:
            entry(f.name, defaults[f.name], docs.get(f.name), f.name in tree.live, "  ")
    out.append("}")
    return "\n".join(out) + "\n"
