"""Compare what each DVC stage read and wrote (sitecustomize.py in this folder records it) with
what its lock entry declares: ``problems(root, folder, allow)`` lists, per stage,

* a file it opened, a folder it listed or a module of this repository it imported that lies in
  none of its dependencies, params files or outputs (a missing dependency: the stage would not
  re-run when that file changes, and its output would go stale);
* a file it wrote outside its outputs (an undeclared output: DVC neither caches nor removes it);
* a dependency it never touched (a coarse dependency: an edit there re-runs the stage for nothing).

Never counted, as no concern of DVC's: git's and DVC's own folders, the MLflow store, the package
metadata of the editable install, byte-code caches, this folder, and a package ``__init__.py``
that holds only a docstring (importing it can change nothing; one with code is a dependency like
any module).

The rest is allowed only by an :class:`Allow` entry, each with its reason, and by one rule:

* **Validation-only imports.** ``dualcross/config.py`` (a dependency of every stage that loads
  params.yaml) imports a few modules to check the values (``Allow.validation``: the tables, the
  method and shift registries, the detection classes, the model section's schema). The values a
  stage uses reach it through its ``data/params/<kind>.json``, which the params stage writes and
  which depends on those modules. Such a module may stay undeclared only while nothing else the
  stage imports imports it (found in the source, imports inside functions included): a stage that
  uses it itself must depend on it.
"""
from __future__ import annotations

import ast
import fnmatch
import json
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from dualcross.runner import LOCK_GLOBS

IGNORED = (".git", ".dvc", "mlruns", "tests/depaudit")
IGNORED_NAMES = ("__pycache__",)
CONFIG = "dualcross/config.py"


@dataclass
class Seen:
    read: set[str] = field(default_factory=set)         # opened for reading, or listed
    written: set[str] = field(default_factory=set)
    modules: set[str] = field(default_factory=set)


@dataclass
class Declared:
    deps: list[str]
    params: list[str]                                   # params files (DVC's params:, key-level)
    outs: list[str]


@dataclass
class Allow:
    """What may differ from a stage's declaration, each ``{pattern: why}``. A pattern is an
    fnmatch pattern of a path, or ``<stage pattern>|<path pattern>`` for some stages only (the
    stage as DVC addresses it, e.g. ``*student@*-lidar_teacher_on_target-*``)."""
    reads: dict[str, str] = field(default_factory=dict)       # read without depending on it
    writes: dict[str, str] = field(default_factory=dict)      # written outside the outputs
    unread: dict[str, str] = field(default_factory=dict)      # depended on, never read
    validation: tuple[str, ...] = ()                          # validation-only imports (module docstring)
    # {(importer, module): why}: an import the validation-only rule does not count (a module
    # imported only to word an error message, say)
    edges: dict[tuple[str, str], str] = field(default_factory=dict)

    @staticmethod
    def matches(table: dict[str, str], address: str, path: str) -> bool:
        for pattern in table:
            stage, _, rest = pattern.rpartition("|")
            if fnmatch.fnmatchcase(path, rest) and (not stage or fnmatch.fnmatchcase(address, stage)):
                return True
        return False


def records(folder: Path) -> dict[str, Seen]:
    """{DVC stage address: what its processes read, wrote and imported}."""
    seen: dict[str, Seen] = {}
    for path in sorted(Path(folder).glob("*.jsonl")):
        for line in path.read_text().splitlines():
            if not line.strip():
                continue
            rec = json.loads(line)
            entry = seen.setdefault(rec["stage"], Seen())
            {"read": entry.read, "list": entry.read, "write": entry.written,
             "module": entry.modules}[rec["kind"]].add(rec["path"])
    return seen


def declared(root: Path) -> dict[str, Declared]:
    """{DVC stage address (as DVC_STAGE gives it): its lock entry's deps, params files, outs}."""
    root = Path(root)
    out: dict[str, Declared] = {}
    for lock in sorted(lock for pattern in LOCK_GLOBS for lock in root.glob(pattern)):
        folder = lock.parent.relative_to(root).as_posix()
        for name, entry in (yaml.safe_load(lock.read_text()) or {}).get("stages", {}).items():
            address = name if folder == "." else f"{folder}/dvc.yaml:{name}"
            out[address] = Declared(deps=[d["path"] for d in entry.get("deps", [])],
                                    params=list(entry.get("params", {})),
                                    outs=[o["path"] for o in entry.get("outs", [])])
    return out


def _ignored(path: str) -> bool:
    parts = path.split("/")
    return (any(path == p or path.startswith(p + "/") for p in IGNORED)
            or any(n in parts for n in IGNORED_NAMES)
            or parts[0].startswith("mlflow.db") or parts[0].endswith(".egg-info"))


def _under(path: str, roots: list[str]) -> bool:
    return any(path == r or path.startswith(r.rstrip("/") + "/") for r in roots)


def _docstring_only(file: Path) -> bool:
    if file.name != "__init__.py" or not file.is_file():
        return False
    body = ast.parse(file.read_text()).body
    return all(isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant) for node in body)


def _module_name(path: str) -> str:
    name = path[:-len(".py")].replace("/", ".")
    return name[:-len(".__init__")] if name.endswith(".__init__") else name


def imported_names(root: Path, path: str) -> set[str]:
    """The dotted names the source of module ``path`` imports anywhere (functions included), with
    ``from a import b`` giving both ``a`` and ``a.b``; relative imports resolved."""
    file = Path(root) / path
    package = _module_name(path) if file.name == "__init__.py" else _module_name(path).rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(ast.parse(file.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                parent = ".".join(parts[:len(parts) - node.level + 1])
                base = f"{parent}.{base}" if base else parent
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)
    return names


def validation_only(root: Path, modules: set[str], declared_deps: list[str], candidates: tuple[str, ...],
                    ignored_edges=()) -> set[str]:
    """The undeclared ``candidates`` among a stage's ``modules`` that only config.py (or another
    such module) imports (module docstring); an (importer, module) pair of ``ignored_edges`` is
    not counted."""
    if not _under(CONFIG, declared_deps):
        return set()
    left = {m for m in modules if m in candidates and not _under(m, declared_deps)}
    importers = {m: imported_names(root, m) for m in modules if m.endswith(".py")}
    while True:
        drop = {m for m in left
                if any(_module_name(m) in names for other, names in importers.items()
                       if other != m and other != CONFIG and other not in left
                       and (other, m) not in ignored_edges)}
        if not drop:
            return left
        left -= drop


def problems(root: Path, folder: Path, allow: Allow | None = None) -> list[str]:
    """Every mismatch (module docstring), one line each naming the stage and the path."""
    root = Path(root)
    allow = allow or Allow()
    stages = declared(root)
    found: list[str] = []
    for address, seen in sorted(records(folder).items()):
        if address not in stages:
            found.append(f"{address}: recorded, but no lock entry declares this stage")
            continue
        decl = stages[address]
        inputs = [*decl.deps, *decl.params, *decl.outs]
        for path in sorted(seen.read):
            if not (_ignored(path) or _under(path, inputs) or Allow.matches(allow.reads, address, path)):
                found.append(f"{address}: reads {path}, which is not one of its dependencies")
        for path in sorted(seen.written):
            if not (_ignored(path) or _under(path, decl.outs) or Allow.matches(allow.writes, address, path)):
                found.append(f"{address}: writes {path}, which is not one of its outputs")
        local = {m for m in seen.modules if not m.startswith("/")}
        validated = validation_only(root, local, decl.deps, allow.validation, allow.edges)
        for path in sorted(seen.modules):
            if path.startswith("/"):
                found.append(f"{address}: imports {path}, this project's code from outside the repository")
            elif not (_ignored(path) or _under(path, decl.deps) or path in validated
                      or _docstring_only(root / path)):
                found.append(f"{address}: imports {path}, which is not one of its dependencies")
        touched = seen.read | seen.written | seen.modules
        for dep in dict.fromkeys(decl.deps):
            if not (any(_under(p, [dep]) for p in touched)
                    or Allow.matches(allow.unread, address, dep)):
                found.append(f"{address}: depends on {dep} but never reads it")
    return found
