"""Declarative validation of TOML configuration files that reports every problem of a file at once.

A spec is a tree of `Field` (one typed value with unit, default, range or choices and a doc line), `Table`
(a TOML table of entries) and `TableArray` (an array of tables, ``[[targets]]``). `check_table` walks a parsed
TOML dict against a spec, fills defaults and records each problem (file, key path such as ``targets[3].depth``,
what was expected, what was found, a "did you mean" hint for unknown keys or choices) in a `Report`; cross-field
checks add their own problems to the same report. `Report.raise_if_any` raises a `ConfigError` holding the list.
Paths are 0-based (``targets[0]`` is the first ``[[targets]]`` table); line numbers are looked up best-effort.
"""

from __future__ import annotations

import difflib
import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

FieldKind = Literal["float", "int", "bool", "str", "list[float]"]


class _Sentinel:
    def __init__(self, name: str) -> None:
        self._name = name

    def __repr__(self) -> str:
        return self._name


REQUIRED: Any = _Sentinel("REQUIRED")  # a Field default: the key must be given
INVALID: Any = _Sentinel("INVALID")  # the value stored for a key whose value failed its check


@dataclass(frozen=True)
class Problem:
    """One thing wrong in a configuration file."""

    file: str
    path: str  # key path, e.g. "targets[3].depth"; "" for the whole file
    expected: str
    found: str
    hint: str = ""
    line: int | None = None
    col: int | None = None

    def __str__(self) -> str:
        where = self.file
        if self.line is not None:
            where += f":{self.line}"
            if self.col is not None:
                where += f":{self.col}"
        key = f" {self.path}:" if self.path else ""
        text = f"{where}:{key} expected {self.expected}, found {self.found}"
        return text + (f" ({self.hint})" if self.hint else "")


class ConfigError(ValueError):
    """A configuration file (or its overrides) has problems; `problems` lists all of them."""

    def __init__(self, problems: list[Problem]) -> None:
        self.problems = list(problems)
        super().__init__(self.report())

    def __reduce__(self):  # pickles with its problems (dask / multiprocessing workers)
        return (ConfigError, (self.problems,))

    def report(self) -> str:
        """The readable multi-line report: a header line, then one line per problem."""
        files = sorted({p.file for p in self.problems})
        n = len(self.problems)
        head = f"{n} problem{'s' if n != 1 else ''} in {', '.join(files) or 'configuration'}:"
        ordered = sorted(self.problems, key=lambda p: (p.file, p.line is None, p.line or 0))
        return "\n".join([head] + [f"  - {p}" for p in ordered])

    def __str__(self) -> str:
        return self.report()


@dataclass(frozen=True)
class Field:
    """One scalar (or list of numbers) key of a table."""

    name: str
    kind: FieldKind
    doc: str
    unit: str = ""  # "" for dimensionless / text
    default: Any = REQUIRED  # REQUIRED, None (optional or derived; see default_doc) or a value
    default_doc: str = ""  # how the docs state a derived default
    ge: float | None = None
    gt: float | None = None
    le: float | None = None
    lt: float | None = None
    choices: tuple[Any, ...] | None = None
    pattern: str | None = None  # full-match regex for "str" fields
    pattern_doc: str = ""  # readable form of the pattern, e.g. "'U-<dx cm>' or '3X-<dx cm>'"
    min_items: int = 0  # for list kinds
    max_items: int | None = None  # for list kinds

    def range_text(self) -> str:
        """The allowed range as text, e.g. '> 0' or '0 <= x < 360'."""
        lo = f"{_num(self.ge)} <= " if self.ge is not None else (f"{_num(self.gt)} < " if self.gt is not None else "")
        hi = f" <= {_num(self.le)}" if self.le is not None else (f" < {_num(self.lt)}" if self.lt is not None else "")
        if lo and hi:
            return f"{lo}x{hi}"
        if lo:
            return (">= " + _num(self.ge)) if self.ge is not None else ("> " + _num(self.gt))
        if hi:
            return hi.strip()
        return ""

    def expected_text(self) -> str:
        """What a valid value looks like, for error messages."""
        if self.choices is not None:
            return "one of " + ", ".join(toml_literal(c) for c in self.choices)
        if self.pattern is not None:
            return self.pattern_doc or f"a string matching {self.pattern!r}"
        words = {"float": "a number", "int": "an integer", "bool": "true or false", "str": "a string",
                 "list[float]": "an array of numbers"}[self.kind]
        rng = self.range_text()
        if rng:
            words += (" with each item " if self.kind == "list[float]" else " ") + rng
        if self.unit:
            words += f" [{self.unit}]"
        return words


@dataclass(frozen=True)
class Table:
    """A TOML table: its fields, sub-tables and arrays of tables."""

    name: str
    entries: tuple[Field | Table | TableArray, ...]
    doc: str = ""
    required: bool = False  # the table must appear in the file (else it is filled from defaults)
    optional: bool = False  # an absent table gives None instead of its defaults
    extra_ok: tuple[str, ...] = ()  # keys accepted without checking (and dropped), e.g. other files' sections

    def entry(self, name: str) -> Field | Table | TableArray:
        """The entry named `name`."""
        for e in self.entries:
            if e.name == name:
                return e
        raise KeyError(name)


@dataclass(frozen=True)
class TableArray:
    """A TOML array of tables, e.g. ``[[targets]]``."""

    name: str
    item: Table
    doc: str = ""
    min_items: int = 0


@dataclass
class Report:
    """Collects problems of one file; looks up line numbers of key paths when the file text is known."""

    file: str
    text: str | None = None
    origins: dict[str, str] = field(default_factory=dict)  # key path -> where its value came from (overrides)
    problems: list[Problem] = field(default_factory=list)
    _lines: dict[str, int] | None = None

    def add(self, path: str, expected: str, found: str, hint: str = "") -> None:
        """Record one problem at key `path`."""
        origin = self._origin(path)
        if origin:  # the value came from an override, not from a line of the file
            hint = f"{hint}; {origin}" if hint else origin
        line = None if origin else self.line_of(path)
        self.problems.append(Problem(self.file, path, expected, found, hint, line))

    def line_of(self, path: str) -> int | None:
        """Best-effort 1-based line of key `path` in the file text (None when unknown)."""
        if self.text is None:
            return None
        if self._lines is None:
            self._lines = _line_index(self.text)
        p = path
        while p:
            if p in self._lines:
                return self._lines[p]
            p = re.sub(r"(\.[^.\[\]]+|\[\d+\]|^[^.\[\]]+)$", "", p)
        return None

    def _origin(self, path: str) -> str:
        for key, origin in self.origins.items():
            if path == key or path.startswith(key + ".") or path.startswith(key + "["):
                return origin
        return ""

    def raise_if_any(self) -> None:
        """Raise ConfigError with all recorded problems, if there are any."""
        if self.problems:
            raise ConfigError(self.problems)


def read_toml(path: str | Path) -> tuple[dict[str, Any], str]:
    """Parse a TOML file; a syntax error becomes a ConfigError naming the line and column."""
    p = Path(path)
    data = p.read_bytes()  # FileNotFoundError propagates: it names the file
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ConfigError([Problem(str(path), "", "UTF-8 text", f"an undecodable byte at offset {exc.start}", "",
                                   line)]) from None
    try:
        return tomllib.loads(text), text
    except tomllib.TOMLDecodeError as exc:
        msg = str(exc)
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        line, col = (int(m.group(1)), int(m.group(2))) if m else (None, None)
        what = re.sub(r"\s*\(at line \d+, column \d+\)", "", msg) or "invalid TOML"
        m2 = re.search(r"\(at end of document\)", msg)
        if m2:
            line = text.count("\n") + 1
            what = what.replace(" (at end of document)", "")
        raise ConfigError([Problem(str(path), "", "valid TOML syntax", f"a syntax error: {what}", "",
                                   line, col)]) from None


def check_table(spec: Table, data: Any, path: str, report: Report) -> dict[str, Any]:
    """Check `data` against table `spec`; return the values with defaults filled (INVALID where a check failed)."""
    if not isinstance(data, dict):
        report.add(path, f"a table [{path or spec.name}]", describe(data))
        data = {}
    out: dict[str, Any] = {}
    known = [e.name for e in spec.entries]
    for key in data:
        if key not in known and key not in spec.extra_ok:
            kpath = _join(path, key)
            guess = difflib.get_close_matches(key, known, n=1, cutoff=0.6)
            where = f"[{path}]" if path else "the top level"
            hint = f"did you mean '{_join(path, guess[0])}'?" if guess else f"known keys: {', '.join(known)}"
            report.add(kpath, f"a known key of {where}", f"unknown key '{key}'", hint)
    for entry in spec.entries:
        kpath = _join(path, entry.name)
        if isinstance(entry, Field):
            out[entry.name] = check_field(entry, data.get(entry.name, REQUIRED), kpath, report)
        elif isinstance(entry, Table):
            if entry.name not in data and entry.required:
                report.add(kpath, f"a table [{kpath}]", "nothing (the table is missing)")
                out[entry.name] = check_table(entry, {}, kpath, Report(report.file))  # defaults, no new problems
                continue
            if entry.name not in data and entry.optional:
                out[entry.name] = None
                continue
            out[entry.name] = check_table(entry, data.get(entry.name, {}), kpath, report)
        else:
            out[entry.name] = check_table_array(entry, data.get(entry.name, []), kpath, report)
    return out


def check_table_array(spec: TableArray, data: Any, path: str, report: Report) -> list[dict[str, Any]]:
    """Check an array of tables; return the checked items."""
    if not isinstance(data, list) or not all(isinstance(d, dict) for d in data):
        report.add(path, f"an array of tables [[{path}]]", describe(data))
        return []
    if len(data) < spec.min_items:
        report.add(path, f"at least {spec.min_items} [[{path}]] table(s)", f"{len(data)}")
    return [check_table(spec.item, item, f"{path}[{i}]", report) for i, item in enumerate(data)]


def check_field(spec: Field, value: Any, path: str, report: Report) -> Any:
    """Check one value against its field spec; return it (typed), the default, or INVALID."""
    if value is REQUIRED:
        if spec.default is REQUIRED:
            report.add(path, spec.expected_text(), "nothing (the key is required)")
            return INVALID
        return list(spec.default) if isinstance(spec.default, list) else spec.default
    typed = _typed(spec, value)
    if typed is INVALID:
        report.add(path, spec.expected_text(), describe(value))
        return INVALID
    if spec.choices is not None and typed not in spec.choices:
        guess = difflib.get_close_matches(str(typed), [str(c) for c in spec.choices], n=1, cutoff=0.5)
        report.add(path, spec.expected_text(), describe(value), f"did you mean {guess[0]!r}?" if guess else "")
        return INVALID
    if spec.pattern is not None and not re.fullmatch(spec.pattern, typed):
        report.add(path, spec.expected_text(), describe(value))
        return INVALID
    items = typed if spec.kind == "list[float]" else ([typed] if spec.kind in ("float", "int") else [])
    if spec.kind == "list[float]" and not spec.min_items <= len(items) <= (spec.max_items or len(items)):
        count = (f"{spec.min_items}" if spec.min_items == spec.max_items
                 else f"{spec.min_items} to {spec.max_items}" if spec.max_items else f"at least {spec.min_items}")
        report.add(path, f"{spec.expected_text()} with {count} item(s)", describe(value))
        return INVALID
    for x in items:
        if not _in_range(spec, x):
            report.add(path, spec.expected_text(), describe(value))
            return INVALID
    return typed


def valid(*values: Any) -> bool:
    """True when none of the values is INVALID (cross-field checks run only on valid inputs)."""
    return all(v is not INVALID for v in values)


def describe(value: Any) -> str:
    """A short readable description of a TOML value for 'found ...' (short numbers, else its TOML literal)."""
    if isinstance(value, float):
        return _num(value)
    if isinstance(value, str):
        return f"the string {toml_literal(value)}"
    if isinstance(value, dict):
        return "a table"
    if isinstance(value, list) and not (len(value) <= 6 and all(isinstance(v, (int, float, str)) for v in value)):
        return f"an array of {len(value)} item(s)"
    if isinstance(value, (int, list)):  # bool is an int
        return toml_literal(value)
    return type(value).__name__


def spec_markdown(spec: Table, path: str = "") -> str:
    """Markdown reference tables (key, type, unit, default, allowed, meaning) for every key of a spec."""
    rows: list[str] = []
    subs: list[str] = []
    for e in spec.entries:
        kpath = _join(path, e.name)
        if isinstance(e, Field):
            rows.append(f"| `{kpath}` | {_kind_doc(e)} | {e.unit or '-'} | {_default_doc(e)} | "
                        f"{_allowed_doc(e)} | {e.doc} |")
        elif isinstance(e, Table):
            subs.append(spec_markdown(e, kpath))
        else:
            subs.append(spec_markdown(e.item, kpath + "[]").replace(f"### `[{kpath}[]]`", f"### `[[{kpath}]]`"))
    head = f"### `[{path}]`" if path else "### top level"
    doc = f"\n\n{spec.doc}" if spec.doc else ""
    table = ""
    if rows:
        table = ("\n\n| key | type | unit | default | allowed | meaning |\n| --- | --- | --- | --- | --- | --- |\n"
                 + "\n".join(rows))
    parts = [head + doc + table] if (rows or doc) else []
    return "\n\n".join(parts + subs)


def _kind_doc(f: Field) -> str:
    return {"float": "float", "int": "int", "bool": "bool", "str": "string", "list[float]": "array of float"}[f.kind]


def _default_doc(f: Field) -> str:
    if f.default_doc:
        return f.default_doc
    if f.default is REQUIRED:
        return "**required**"
    if f.default is None:
        return "none"
    return f"`{toml_literal(f.default)}`"


def _allowed_doc(f: Field) -> str:
    if f.choices is not None:
        return " \\| ".join(f"`{toml_literal(c)}`" for c in f.choices)
    if f.pattern is not None:
        return f.pattern_doc.replace("|", "\\|")
    return f.range_text() or "any"


def _typed(spec: Field, value: Any) -> Any:
    if spec.kind == "bool":
        return value if isinstance(value, bool) else INVALID
    if spec.kind == "str":
        return value if isinstance(value, str) else INVALID
    if spec.kind == "int":
        return value if isinstance(value, int) and not isinstance(value, bool) else INVALID
    if spec.kind == "float":
        return _as_float(value)
    if spec.kind == "list[float]":
        if not isinstance(value, list):
            return INVALID
        out = [_as_float(v) for v in value]
        return INVALID if any(v is INVALID for v in out) else out
    raise ValueError(f"unknown field kind {spec.kind!r}")


def _as_float(value: Any) -> Any:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return INVALID
    x = float(value)
    return INVALID if math.isnan(x) else x


def _in_range(spec: Field, x: float) -> bool:
    return not ((spec.ge is not None and x < spec.ge) or (spec.gt is not None and x <= spec.gt)
                or (spec.le is not None and x > spec.le) or (spec.lt is not None and x >= spec.lt))


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def fmt(x: float) -> str:
    """A number as short text for messages: 3e9, 0.05, 1.66667e-10, inf."""
    return _num(float(x))


def _num(x: float | None) -> str:
    if x is None:
        return ""
    if isinstance(x, float) and math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return re.sub(r"e([+-])0*(\d)", lambda m: "e" + ("-" if m.group(1) == "-" else "") + m.group(2), f"{x:g}")


def toml_literal(v: Any) -> str:
    """TOML literal that tomllib reads back as exactly `v` (bool, int, float incl. inf, str, list/tuple of these)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isinf(v):
            return _num(v)
        short = _num(v)  # 1.5e9 rather than 1500000000.0 where that is exact
        return short if "e" in short and float(short) == v else repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n") + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_literal(x) for x in v) + "]"
    raise ValueError(f"cannot write {type(v).__name__} value {v!r} as TOML")


def toml_text(data: dict[str, Any]) -> str:
    """TOML text of a dict of scalars, arrays of scalars, tables and arrays of tables (no None values)."""
    lines: list[str] = []
    _emit_table(data, "", lines)
    return "\n".join(lines).lstrip("\n") + "\n"


def _emit_table(d: dict[str, Any], path: str, lines: list[str]) -> None:
    scalars = {k: v for k, v in d.items() if not isinstance(v, dict) and not _is_table_array(v)}
    if path and scalars:
        lines += ["", f"[{path}]"]
    for k, v in scalars.items():
        lines.append(f"{k} = {toml_literal(v)}")
    for k, v in d.items():
        sub = f"{path}.{k}" if path else k
        if isinstance(v, dict):
            _emit_table(v, sub, lines)
        elif _is_table_array(v):
            for item in v:
                flat = {kk: vv for kk, vv in item.items() if not isinstance(vv, dict) and not _is_table_array(vv)}
                lines += ["", f"[[{sub}]]"] + [f"{kk} = {toml_literal(vv)}" for kk, vv in flat.items()]


def _is_table_array(v: Any) -> bool:
    return isinstance(v, list) and len(v) > 0 and all(isinstance(x, dict) for x in v)


_KEY = r'(?:[A-Za-z0-9_\-]+|"[^"]*")'
_DOTTED = rf"{_KEY}(?:\s*\.\s*{_KEY})*"


def _split_dotted(text: str) -> list[str]:
    return [k.strip().strip('"') for k in re.findall(_KEY, text)]


def _line_index(text: str) -> dict[str, int]:
    """Map key paths to 1-based line numbers for plain TOML (headers, arrays of tables, key = value lines)."""
    lines: dict[str, int] = {}
    counts: dict[str, int] = {}
    prefix = ""
    in_multiline = False
    for n, raw in enumerate(text.splitlines(), start=1):
        s = raw.strip()
        quotes = s.count('"""') + s.count("'''")
        if in_multiline:
            in_multiline = quotes % 2 == 0
            continue
        if quotes % 2 == 1:
            in_multiline = True
        m = re.match(rf"^\[\[\s*({_DOTTED})\s*\]\]", s)
        if m:
            keys = _split_dotted(m.group(1))
            base = _join(_resolve_prefix(keys[:-1], counts), keys[-1])
            i = counts.get(base, 0)
            counts[base] = i + 1
            prefix = f"{base}[{i}]"
            lines.setdefault(prefix, n)
            lines.setdefault(base, n)
            continue
        m = re.match(rf"^\[\s*({_DOTTED})\s*\]", s)
        if m:
            prefix = _resolve_prefix(_split_dotted(m.group(1)), counts)
            lines.setdefault(prefix, n)
            continue
        m = re.match(rf"^({_DOTTED})\s*=", s)
        if m:
            key = ".".join(_split_dotted(m.group(1)))
            lines.setdefault(_join(prefix, key), n)
    return lines


def _resolve_prefix(keys: list[str], counts: dict[str, int]) -> str:
    """Turn a header's dotted keys into a path, indexing into the latest element of arrays of tables."""
    path = ""
    for k in keys:
        path = _join(path, k)
        if path in counts and counts[path] > 0:
            path = f"{path}[{counts[path] - 1}]"
    return path
