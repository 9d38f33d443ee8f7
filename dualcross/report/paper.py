"""The paper's published numbers, loaded from ``paper_tables.yaml`` (next to this module).

The YAML holds every numeric results table of the DualCross paper (main paper and appendix), one
entry per printed (sub-)table; its header comment documents the layout. This module parses it into
frozen dataclasses and validates it strictly (unknown or missing keys, duplicate ids, a row
without a value for some column, ...): every problem is reported on its own line.

    tables = load_paper_tables()
    paper_value(tables, "day2night", "dualcross", "vehicle")   # -> 17.0
    paper_records(tables)   # flat records: table, shift, method, class, split, metric, value, ...

A value of ``None`` means the paper prints no number in that cell (e.g. the reference row of a
difference column); unknown table / method / column ids raise ``KeyError``.
"""
from __future__ import annotations

import types
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Mapping

import yaml

DEFAULT_PATH = Path(__file__).with_name("paper_tables.yaml")

CLASSES = ("vehicle", "road", "lane")


class PaperTablesError(ValueError):
    """``paper_tables.yaml`` is malformed; ``problems`` has one line per problem."""

    def __init__(self, problems: list[str], source: str = "paper_tables.yaml"):
        self.problems = problems
        super().__init__(f"{source}: invalid paper tables:\n  " + "\n  ".join(problems))


@dataclass(frozen=True)
class PaperMetric:
    id: str
    unit: str
    higher_is_better: bool
    description: str


@dataclass(frozen=True)
class PaperColumn:
    """A value column. ``shift`` is resolved: the column's own or else the table's."""

    id: str
    label: str
    metric: str
    cls: str | None                 # vehicle / road / lane, or None (detection, complexity, CEE)
    shift: str | None
    diff_of: str | None = None      # for a printed difference column: the column it differs


@dataclass(frozen=True)
class FlagColumn:
    id: str
    label: str


@dataclass(frozen=True)
class PaperRow:
    method: str
    label: str
    values: Mapping[str, float | None]
    flags: Mapping[str, bool]
    bold: tuple[str, ...] = ()
    marks: Mapping[str, str] = field(default_factory=lambda: types.MappingProxyType({}))
    group: str | None = None
    note: str | None = None

    def value(self, column: str) -> float | None:
        if column not in self.values:
            raise KeyError(f"row {self.method!r} has no column {column!r}; columns: {list(self.values)}")
        return self.values[column]

    @property
    def da(self) -> bool | None:
        """The DA (domain adaptation) check mark, where the table has one."""
        return self.flags.get("da")

    @property
    def cm(self) -> bool | None:
        """The CM (cross-modality) check mark, where the table has one."""
        return self.flags.get("cm")


@dataclass(frozen=True)
class PaperTable:
    id: str
    latex_label: str
    caption: str
    shift: str | None
    split: str | None
    columns: tuple[PaperColumn, ...]
    rows: tuple[PaperRow, ...]
    flag_columns: tuple[FlagColumn, ...] = ()
    latex_part: int | None = None
    note: str | None = None

    @property
    def column_ids(self) -> tuple[str, ...]:
        return tuple(c.id for c in self.columns)

    @property
    def methods(self) -> tuple[str, ...]:
        return tuple(r.method for r in self.rows)

    def column(self, column: str) -> PaperColumn:
        for c in self.columns:
            if c.id == column:
                return c
        raise KeyError(f"table {self.id!r} has no column {column!r}; columns: {list(self.column_ids)}")

    def row(self, method: str) -> PaperRow:
        for r in self.rows:
            if r.method == method:
                return r
        raise KeyError(f"table {self.id!r} has no method {method!r}; methods: {list(self.methods)}")

    def value(self, method: str, column: str) -> float | None:
        self.column(column)
        return self.row(method).value(column)


@dataclass(frozen=True)
class PaperFact:
    """A number the paper's text gives outside the tables; ``quote`` is verbatim LaTeX."""

    id: str
    value: float
    unit: str
    printed: str
    quote: str
    section: str
    note: str | None = None


@dataclass(frozen=True)
class NotTranscribed:
    latex_label: str
    what: str
    reason: str


@dataclass(frozen=True)
class PaperDocument:
    metrics: Mapping[str, PaperMetric]
    tables: Mapping[str, PaperTable]
    facts: Mapping[str, PaperFact]
    not_transcribed: tuple[NotTranscribed, ...]


# --------------------------------------------------------------------------------------------
# Loading and validation
# --------------------------------------------------------------------------------------------

_TABLE_KEYS = {"id": True, "latex_label": True, "caption": True, "shift": True, "split": True,
               "columns": True, "rows": True, "flag_columns": False, "latex_part": False, "note": False}
_COLUMN_KEYS = {"id": True, "label": True, "metric": True, "class": True, "shift": False, "diff_of": False}
_ROW_KEYS = {"method": True, "label": True, "values": True, "flags": False, "bold": False,
             "marks": False, "group": False, "note": False}
_FACT_KEYS = {"id": True, "value": True, "unit": True, "printed": True, "quote": True,
              "section": True, "note": False}
_METRIC_KEYS = {"unit": True, "higher_is_better": True, "description": True}
_NOT_TRANSCRIBED_KEYS = {"latex_label": True, "what": True, "reason": True}
_TOP_KEYS = {"metrics": True, "tables": True, "not_transcribed": True, "facts": True}


def _check_keys(obj: Any, spec: dict[str, bool], where: str, problems: list[str]) -> bool:
    if not isinstance(obj, dict):
        problems.append(f"{where}: expected a mapping, got {type(obj).__name__}")
        return False
    for key in obj:
        if key not in spec:
            problems.append(f"{where}.{key}: unknown key (known: {sorted(spec)})")
    ok = True
    for key, required in spec.items():
        if required and key not in obj:
            problems.append(f"{where}.{key}: missing")
            ok = False
    return ok


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _opt_str(x: Any, where: str, problems: list[str]) -> str | None:
    if x is not None and not isinstance(x, str):
        problems.append(f"{where}: expected a string or null, got {x!r}")
        return None
    return x


def _parse_metrics(raw: Any, problems: list[str]) -> dict[str, PaperMetric]:
    metrics: dict[str, PaperMetric] = {}
    if not isinstance(raw, dict):
        problems.append("metrics: expected a mapping")
        return metrics
    for mid, m in raw.items():
        if _check_keys(m, _METRIC_KEYS, f"metrics.{mid}", problems):
            metrics[mid] = PaperMetric(mid, str(m["unit"]), bool(m["higher_is_better"]), str(m["description"]))
    return metrics


def _parse_table(raw: Any, where: str, metrics: Mapping[str, PaperMetric],
                 problems: list[str]) -> PaperTable | None:
    if not _check_keys(raw, _TABLE_KEYS, where, problems):
        return None
    where = f"tables[{raw['id']}]"
    shift = _opt_str(raw["shift"], f"{where}.shift", problems)
    latex_part = raw.get("latex_part")
    if latex_part is not None and (not isinstance(latex_part, int) or latex_part < 1):
        problems.append(f"{where}.latex_part: expected a positive integer, got {latex_part!r}")

    flag_columns: list[FlagColumn] = []
    for i, fc in enumerate(raw.get("flag_columns") or []):
        if _check_keys(fc, {"id": True, "label": True}, f"{where}.flag_columns[{i}]", problems):
            flag_columns.append(FlagColumn(str(fc["id"]), str(fc["label"])))
    flag_ids = [f.id for f in flag_columns]
    if len(set(flag_ids)) != len(flag_ids):
        problems.append(f"{where}.flag_columns: duplicate ids {flag_ids}")

    columns: list[PaperColumn] = []
    raw_columns = raw["columns"] if isinstance(raw["columns"], list) else []
    if not raw_columns:
        problems.append(f"{where}.columns: expected a non-empty list")
    for i, c in enumerate(raw_columns):
        cw = f"{where}.columns[{i}]"
        if not _check_keys(c, _COLUMN_KEYS, cw, problems):
            continue
        if c["metric"] not in metrics:
            problems.append(f"{cw}.metric: {c['metric']!r} is not one of metrics {sorted(metrics)}")
        if c["class"] is not None and c["class"] not in CLASSES:
            problems.append(f"{cw}.class: expected one of {list(CLASSES)} or null, got {c['class']!r}")
        if "shift" in c and shift is not None and c["shift"] != shift:
            problems.append(f"{cw}.shift: {c['shift']!r} contradicts the table's shift {shift!r}")
        columns.append(PaperColumn(id=str(c["id"]), label=str(c["label"]), metric=str(c["metric"]),
                                   cls=c["class"], shift=c.get("shift", shift), diff_of=c.get("diff_of")))
    col_ids = [c.id for c in columns]
    if len(set(col_ids)) != len(col_ids):
        problems.append(f"{where}.columns: duplicate ids {col_ids}")
    overlap = set(col_ids) & set(flag_ids)
    if overlap:
        problems.append(f"{where}: ids used both as column and flag column: {sorted(overlap)}")
    for c in columns:
        if c.diff_of is not None and (c.diff_of not in col_ids or c.diff_of == c.id):
            problems.append(f"{where}.columns[{c.id}].diff_of: {c.diff_of!r} is not another column")

    rows: list[PaperRow] = []
    raw_rows = raw["rows"] if isinstance(raw["rows"], list) else []
    if not raw_rows:
        problems.append(f"{where}.rows: expected a non-empty list")
    for i, r in enumerate(raw_rows):
        rw = f"{where}.rows[{i}]"
        if not _check_keys(r, _ROW_KEYS, rw, problems):
            continue
        rw = f"{where}.rows[{r['method']}]"
        values: dict[str, float | None] = {}
        raw_values = r["values"] if isinstance(r["values"], dict) else {}
        if set(raw_values) != set(col_ids):
            problems.append(f"{rw}.values: keys {sorted(raw_values)} != columns {sorted(col_ids)} "
                            f"(write an explicit null for a blank cell)")
        for cid in col_ids:
            v = raw_values.get(cid)
            if v is not None and not _is_number(v):
                problems.append(f"{rw}.values.{cid}: expected a number or null, got {v!r}")
                v = None
            values[cid] = None if v is None else float(v)
        raw_flags = r.get("flags") or {}
        if set(raw_flags) != set(flag_ids):
            problems.append(f"{rw}.flags: keys {sorted(raw_flags)} != flag columns {sorted(flag_ids)}")
        for k, v in raw_flags.items():
            if not isinstance(v, bool):
                problems.append(f"{rw}.flags.{k}: expected true/false, got {v!r}")
        bold = tuple(r.get("bold") or ())
        for b in bold:
            if b not in col_ids:
                problems.append(f"{rw}.bold: {b!r} is not a column")
            elif values.get(b) is None:
                problems.append(f"{rw}.bold: column {b!r} has no value")
        marks = dict(r.get("marks") or {})
        for k in marks:
            if k not in col_ids and k not in flag_ids:
                problems.append(f"{rw}.marks: {k!r} is neither a column nor a flag column")
        rows.append(PaperRow(method=str(r["method"]), label=str(r["label"]),
                             values=types.MappingProxyType(values),
                             flags=types.MappingProxyType({k: bool(v) for k, v in raw_flags.items()}),
                             bold=bold, marks=types.MappingProxyType(marks),
                             group=_opt_str(r.get("group"), f"{rw}.group", problems),
                             note=_opt_str(r.get("note"), f"{rw}.note", problems)))
    methods = [r.method for r in rows]
    dup = sorted({m for m in methods if methods.count(m) > 1})
    if dup:
        problems.append(f"{where}.rows: duplicate methods {dup}")

    return PaperTable(id=str(raw["id"]), latex_label=str(raw["latex_label"]), caption=str(raw["caption"]),
                      shift=shift, split=_opt_str(raw["split"], f"{where}.split", problems),
                      columns=tuple(columns), rows=tuple(rows), flag_columns=tuple(flag_columns),
                      latex_part=latex_part, note=_opt_str(raw.get("note"), f"{where}.note", problems))


def load_paper(path: str | Path | None = None) -> PaperDocument:
    """Parse and validate the whole file (tables, facts, metrics, not_transcribed)."""
    path = Path(path) if path is not None else DEFAULT_PATH
    raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    problems: list[str] = []
    if not _check_keys(raw, _TOP_KEYS, "<top>", problems):
        raise PaperTablesError(problems, str(path))
    metrics = _parse_metrics(raw["metrics"], problems)

    tables: dict[str, PaperTable] = {}
    for i, t in enumerate(raw["tables"] or []):
        table = _parse_table(t, f"tables[{i}]", metrics, problems)
        if table is None:
            continue
        if table.id in tables:
            problems.append(f"tables[{i}].id: duplicate table id {table.id!r}")
        tables[table.id] = table
    parts: dict[tuple[str, int | None], str] = {}
    for t in tables.values():
        key = (t.latex_label, t.latex_part)
        if key in parts:
            problems.append(f"tables[{t.id}]: same latex_label/latex_part {key} as {parts[key]!r} "
                            f"(tables sharing a LaTeX table need distinct latex_part)")
        parts[key] = t.id

    facts: dict[str, PaperFact] = {}
    for i, f in enumerate(raw["facts"] or []):
        if not _check_keys(f, _FACT_KEYS, f"facts[{i}]", problems):
            continue
        if f["id"] in facts:
            problems.append(f"facts[{i}].id: duplicate fact id {f['id']!r}")
        if not _is_number(f["value"]):
            problems.append(f"facts[{f['id']}].value: expected a number, got {f['value']!r}")
            continue
        facts[f["id"]] = PaperFact(id=str(f["id"]), value=float(f["value"]), unit=str(f["unit"]),
                                   printed=str(f["printed"]), quote=str(f["quote"]),
                                   section=str(f["section"]), note=f.get("note"))

    not_transcribed: list[NotTranscribed] = []
    for i, n in enumerate(raw["not_transcribed"] or []):
        if _check_keys(n, _NOT_TRANSCRIBED_KEYS, f"not_transcribed[{i}]", problems):
            not_transcribed.append(NotTranscribed(str(n["latex_label"]), str(n["what"]), str(n["reason"])))

    if problems:
        raise PaperTablesError(problems, str(path))
    return PaperDocument(metrics=types.MappingProxyType(metrics), tables=types.MappingProxyType(tables),
                         facts=types.MappingProxyType(facts), not_transcribed=tuple(not_transcribed))


def load_paper_tables(path: str | Path | None = None) -> dict[str, PaperTable]:
    """Table id -> table, in file order (default file: ``paper_tables.yaml`` next to this module)."""
    return dict(load_paper(path).tables)


def load_paper_facts(path: str | Path | None = None) -> dict[str, PaperFact]:
    """Fact id -> the numbers the paper's text gives outside its tables."""
    return dict(load_paper(path).facts)


def paper_value(tables: Mapping[str, PaperTable], table_id: str, method: str, column: str) -> float | None:
    """The paper's number in one cell; ``None`` where the cell is printed blank.

    Raises ``KeyError`` for an unknown table, method or column id.
    """
    if table_id not in tables:
        raise KeyError(f"unknown paper table {table_id!r}; tables: {list(tables)}")
    return tables[table_id].value(method, column)


def iter_paper_records(tables: Mapping[str, PaperTable]) -> Iterator[dict[str, Any]]:
    """One flat record per non-blank cell: table, shift, method, class, split, metric, value (+ column)."""
    for t in tables.values():
        for r in t.rows:
            for c in t.columns:
                v = r.values[c.id]
                if v is None:
                    continue
                yield {"table": t.id, "shift": c.shift, "method": r.method, "class": c.cls,
                       "split": t.split, "metric": c.metric, "value": v, "column": c.id}


def paper_records(tables: Mapping[str, PaperTable]) -> list[dict[str, Any]]:
    return list(iter_paper_records(tables))
