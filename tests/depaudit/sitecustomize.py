"""What a DVC stage's processes read, for the dependency audit (check.py, tests/test_pipeline.py).

Put this folder first on PYTHONPATH and set DUALCROSS_DEP_AUDIT to a folder: every Python
process that DVC starts for a stage (DVC sets DVC_STAGE and DVC_ROOT in the environment of a
stage's command, and its child processes inherit them) then appends to
``<folder>/<pid>.jsonl`` one line per path under the repository that it opens, lists, or imports
a module from (files and folders that exist: a failed probe reads nothing): ``{"stage": <DVC_STAGE>, "kind": "read" | "write" | "list" | "module", "path": <relative>}``
(check.py compares them with the stage's lock entry).
Opens come from Python's audit hook (``open``, ``os.listdir``, ``os.scandir``; C code that opens
files without Python's ``open``, such as SQLite, is not seen); modules from ``sys.modules`` at
exit (a forked worker's modules are its parent's). Processes without DVC_STAGE record nothing.
"""
import os
import sys

_OUT = os.environ.get("DUALCROSS_DEP_AUDIT")
_STAGE = os.environ.get("DVC_STAGE")

if _OUT and _STAGE:
    import atexit
    import json

    _ROOT = os.path.realpath(os.environ.get("DVC_ROOT") or os.getcwd())
    _seen: set = set()
    _WRITE_FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC
    _state = {"pid": None, "file": None, "busy": False}

    def _relative(path):
        if isinstance(path, bytes):
            path = os.fsdecode(path)
        if not isinstance(path, (str, os.PathLike)):
            return None                                  # a file descriptor
        full = os.path.realpath(os.path.join(os.getcwd(), os.fspath(path)))
        if full != _ROOT and not full.startswith(_ROOT + os.sep):
            return None
        return os.path.relpath(full, _ROOT)

    def _write(kind, rel):
        if (kind, rel) in _seen and _state["pid"] == os.getpid():
            return
        _state["busy"] = True
        try:
            if _state["pid"] != os.getpid():            # a forked child: its own file
                _seen.clear()
                _state["pid"] = os.getpid()
                _state["file"] = open(os.path.join(_OUT, f"{os.getpid()}.jsonl"), "a", buffering=1)
            _seen.add((kind, rel))
            _state["file"].write(json.dumps({"stage": _STAGE, "kind": kind, "path": rel}) + "\n")
        finally:
            _state["busy"] = False

    def _hook(event, args):
        if _state["busy"] or event not in ("open", "os.listdir", "os.scandir"):
            return
        try:
            _record(event, args)
        except Exception:                                # an audit hook that raises fails the open
            pass

    def _record(event, args):
        try:
            caller = sys._getframe(2).f_code.co_filename
        except ValueError:                               # no Python caller (the interpreter's start)
            caller = ""
        if caller.startswith("<frozen importlib"):
            return                                       # the import system (modules: at exit)
        if event != "open" and (any(f"{os.sep}{name}{os.sep}" in caller for name in ("importlib", "importlib_metadata"))
                                or caller.endswith("pkgutil.py")):
            return                                       # package metadata scanning sys.path
        if event == "open":
            mode, flags = (list(args[1:3]) + [None, None])[:2]
            if isinstance(mode, str):
                kind = "write" if any(c in mode for c in "wax+") else "read"
            else:                                        # os.open: no mode, the flags say it
                kind = "write" if isinstance(flags, int) and flags & _WRITE_FLAGS else "read"
        else:
            kind = "list"
        rel = _relative(args[0] if args else ".")
        if rel is None:
            return
        full = os.path.join(_ROOT, rel)
        if kind == "read" and not os.path.isfile(full):
            return                                       # a failed probe, or a folder opened to fsync it
        if kind == "list" and not os.path.isdir(full):
            return
        _write(kind, rel)

    def _modules():
        for module in list(sys.modules.values()):
            path = getattr(module, "__file__", None)
            if not path:
                continue
            full = os.path.realpath(path)
            top = module.__name__.split(".")[0]
            if not os.path.isfile(full):
                continue                                 # a module whose __file__ is no file
            if full.startswith(_ROOT + os.sep):
                _write("module", os.path.relpath(full, _ROOT))
            elif top in ("dualcross", "stages", "benchmarks"):
                _write("module", full)                  # this project's code from another checkout

    sys.addaudithook(_hook)
    atexit.register(_modules)
