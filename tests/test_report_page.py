"""The report stage's user-facing outputs: headline metrics, figures, tables and the results page.

A tiny synthetic set of evaluations (two shifts, three methods, two seeds; some evaluations and
curves missing on purpose), loss curves and pictures in a temporary folder, run through
``stages.report`` twice.
"""
from __future__ import annotations

import base64
import hashlib
import html
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest

from tests.conftest import smoke_params

SHIFTS = ["day2night", "nuscenes2lyft"]
METHODS = ["lss", "dualcross", "bn_adapt"]
SEEDS = [0, 1]
# (method, seed) -> target-val IoU fractions; nuScenes -> Lyft measures vehicles only
IOU = {
    ("lss", 0): {"vehicle": 0.10, "road": 0.50, "lane": 0.20},
    ("lss", 1): {"vehicle": 0.12, "road": 0.54, "lane": 0.22},
    ("dualcross", 0): {"vehicle": 0.1234, "road": 0.60, "lane": 0.25},
    ("dualcross", 1): {"vehicle": 0.1357, "road": 0.62, "lane": 0.27},
    ("bn_adapt", 0): {"vehicle": 0.11, "road": 0.55, "lane": 0.21},
    ("bn_adapt", 1): {"vehicle": 0.11, "road": 0.55, "lane": 0.21},
}
# not run yet: bn_adapt on day2night (both seeds), bn_adapt seed 1 on nuscenes2lyft
MISSING = {("day2night", "bn_adapt", 0), ("day2night", "bn_adapt", 1), ("nuscenes2lyft", "bn_adapt", 1)}


def _metrics(shift: str, method: str, seed: int) -> dict:
    iou = dict(IOU[(method, seed)])
    if shift == "nuscenes2lyft":
        iou = {"vehicle": iou["vehicle"], "road": None, "lane": None}
    part = {"samples": 8, "iou": iou, "iou_near": iou, "iou_mid": iou, "iou_far": iou}
    source = {"samples": 8, **{k: {c: (v or 0.3) + 0.01 for c, v in iou.items()}
                               for k in ("iou", "iou_near", "iou_mid", "iou_far")}}
    return {"shift": shift, "method": method, "profile": "smoke", "seed": seed, "dataset": "synthetic",
            "classes": ["vehicle", "road", "lane"], "target_val": part, "source_val": source}


def _png(path: Path, colour: tuple[int, int, int]) -> None:
    from PIL import Image
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.new("RGB", (24, 8), colour).save(path)


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    tmp = tmp_path_factory.mktemp("report_inputs")
    params = smoke_params(tmp, shifts=SHIFTS, methods=METHODS, seeds=SEEDS)
    ev, curves, pictures = tmp / "metrics" / "eval", tmp / "plots" / "student", tmp / "data" / "eval"
    ev.mkdir(parents=True)
    curves.mkdir(parents=True)
    for shift in SHIFTS:
        for method in METHODS:
            for seed in SEEDS:
                if (shift, method, seed) in MISSING:
                    continue
                (ev / f"{shift}-{method}-{seed}.json").write_text(json.dumps(_metrics(shift, method, seed)))
    # loss curves of day2night only (nuscenes2lyft's loss figure is skipped)
    for method in METHODS:
        for seed in SEEDS:
            rows = ["step,L_GT,loss"] + [f"{s},{1.0 / s + 0.01 * seed:.4f},{1.5 / s + 0.02 * seed:.4f}"
                                         for s in (10, 20, 30, 40)]
            (curves / f"day2night-{method}-{seed}.csv").write_text("\n".join(rows) + "\n")
    for i, name in enumerate(("b.png", "a.png", "c.png")):
        _png(pictures / "day2night-dualcross-0" / "pictures" / name, (10 * i, 100, 200))
    _png(pictures / "day2night-lss-0" / "pictures" / "z.png", (200, 0, 0))
    return {"params": params, "eval": ev, "curves": curves, "pictures": pictures, "tmp": tmp}


def _argv(inputs, out: Path, headline: Path) -> list[str]:
    return ["--params", str(inputs["params"]), "--eval", str(inputs["eval"]), "--out", str(out),
            "--headline", str(headline), "--curves", str(inputs["curves"]), "--pictures", str(inputs["pictures"])]


@pytest.fixture(scope="module")
def runs(inputs, tmp_path_factory):
    """The report run twice, into two folders (headline-<name>.json beside them)."""
    from stages import report
    base = tmp_path_factory.mktemp("report_out")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{inputs['tmp']}/no-store.db")   # no store: no MLflow
        for name in ("first", "second"):
            assert report.main(_argv(inputs, base / name, base / f"{name}-headline.json")) == 0
    return [base / "first", base / "second"]


def test_headline(runs):
    headline = json.loads((runs[0].parent / "first-headline.json").read_text())
    assert headline == {
        # dualcross vehicle (12.34 + 13.57) / 2 = 12.955; mean (12.955 + 61 + 26) / 3 = 33.318 -> 33.3
        "day2night": {"lss": 28.0, "dualcross": 33.3, "gain": 5.3},
        "nuscenes2lyft": {"lss": 11.0, "dualcross": 13.0, "bn_adapt": 11.0, "gain": 2.0},
    }


def test_outputs_are_deterministic(runs):
    first, second = runs
    names = sorted(p.relative_to(first).as_posix() for p in first.rglob("*") if p.is_file())
    assert names == sorted(p.relative_to(second).as_posix() for p in second.rglob("*") if p.is_file())
    for name in names:
        assert (first / name).read_bytes() == (second / name).read_bytes(), name
    assert ((first.parent / "first-headline.json").read_bytes()
            == (second.parent / "second-headline.json").read_bytes())


def test_figures(runs):
    figures = runs[0] / "figures"
    assert sorted(p.name for p in figures.iterdir()) == [
        "iou-day2night.png", "iou-nuscenes2lyft.png", "loss-day2night.png",
        # the pictures the page shows, as JPEG copies: dualcross's first two by name, lss's first
        "picture-day2night-dualcross-0-0.jpg", "picture-day2night-dualcross-0-1.jpg", "picture-day2night-lss-0-0.jpg"]
    for p in figures.glob("*.png"):
        data = p.read_bytes()
        assert data.startswith(b"\x89PNG") and len(data) > 5000, p
        assert b"Software" not in data and b"matplotlib" not in data.lower(), p
    page = (runs[0] / "index.html").read_text()
    assert "No loss curves of nuScenes → Lyft" in page         # the skipped figure is said, not a crash


def test_tables_wording(runs):
    tables = (runs[0] / "tables.md").read_text()
    assert "tab:" not in tables
    assert "not chosen: table `separate_tasks`" in tables and "not chosen: table `baselines`" in tables
    # the command of a "not chosen" cell is said once, in the intro, with the tables chosen now
    assert tables.count("python -m dualcross.tables exp-run -S 'tables=[main,<table>]'") == 1
    assert "Not configured: add `dry2rain` to `shifts` in params.yaml, then `dvc repro`" in tables
    # wide_aug is no method of these params, but a table that runs it on day2night would fill the cell
    assert "not chosen: table `ablation_modules`" in tables
    assert "not configured: add `input_fusion_teacher` to `methods` in params.yaml, then `dvc repro`" in tables
    assert ("not run yet: `dvc repro pipelines/evaluate/day2night-0/dvc.yaml:evaluate@day2night-bn_adapt-0 "
            "pipelines/evaluate/day2night-1/dvc.yaml:evaluate@day2night-bn_adapt-1`") in tables
    assert ("n = 1 of 2, not run yet: `dvc repro pipelines/evaluate/nuscenes2lyft-1/dvc.yaml:"
            "evaluate@nuscenes2lyft-bn_adapt-1`") in tables
    for line in tables.splitlines():
        if line.startswith("| method |"):
            header = line.split(" | ")[1:]
            assert all(h.strip(" |").endswith(("this pipeline", "paper", "source val", "target val"))
                       for h in header), line
        elif line.startswith("|") and not line.startswith("|---"):
            assert "(" not in line, line     # parentheses mean nothing in a table: separate columns instead


class _Refs(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs: list[tuple[str, str, str]] = []
        self.tags: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        for name, value in attrs:
            if name in ("src", "href", "srcset", "action", "data", "poster"):
                self.refs.append((tag, name, value or ""))


def test_page_content(runs, inputs):
    page = (runs[0] / "index.html").read_text()
    tables = (runs[0] / "tables.md").read_text()
    for heading in re.findall(r"^### (.+)$", tables, flags=re.M):
        assert html.escape(heading, quote=False) in page, heading
    assert page.count("<table>") >= tables.count("| method |")
    for claim in json.loads((runs[0] / "claims.json").read_text()):
        assert f'id="claim-{claim["id"]}"' in page
        assert re.search(rf'claim-{claim["id"]}">[^<]*</a></th><td>.*?class="verdict v-[a-z]+">'
                         rf'{re.escape(claim["verdict"])}</span>', page), claim["id"]
    # pictures: dualcross's first two by name and lss's first, as data URIs
    import cv2
    pics, figures = inputs["pictures"], runs[0] / "figures"
    for path, copy in ((pics / "day2night-dualcross-0/pictures/a.png", "picture-day2night-dualcross-0-0.jpg"),
                       (pics / "day2night-dualcross-0/pictures/b.png", "picture-day2night-dualcross-0-1.jpg"),
                       (pics / "day2night-lss-0/pictures/z.png", "picture-day2night-lss-0-0.jpg")):
        assert "data:image/jpeg;base64," + base64.b64encode((figures / copy).read_bytes()).decode() in page, copy
        original, shown = cv2.imread(str(path)), cv2.imread(str(figures / copy))
        assert original.shape == shown.shape and abs(original.astype(int) - shown).mean() < 8, copy
    assert "`c.png`" not in page and "c.png" not in page      # the third dualcross picture is not shown
    assert "no pictures of <code>nuscenes2lyft-dualcross-0</code> yet" in page
    # header: digests, no date
    assert "dvc repro report" in page and "dvc status report" in page
    assert not re.search(r"20\d\d-\d\d-\d\d", page)


def test_page_params_digest(runs, inputs, tmp_path):
    from dualcross.config import load
    from dualcross.stage_params import write_stage_params
    written = {p.name: p for p in write_stage_params(load(inputs["params"]), tmp_path)}
    digest = hashlib.sha256(written["report.json"].read_bytes()).hexdigest()
    assert digest in (runs[0] / "index.html").read_text()


def test_page_is_offline(runs):
    page = (runs[0] / "index.html").read_text()
    parser = _Refs()
    parser.feed(page)
    assert parser.refs, "expected images and anchors"
    for tag, name, value in parser.refs:
        assert value.startswith("data:") or value.startswith("#"), (tag, name, value[:60])
    assert "script" not in parser.tags and "link" not in parser.tags and "iframe" not in parser.tags
    assert "http://" not in page and "https://" not in page
    assert "@import" not in page and "url(" not in page
    images = [v for t, n, v in parser.refs if t == "img"]
    assert len(images) == 3 + 3      # figures: loss + 2 IoU; pictures: 2 dualcross + 1 lss


def test_summary(inputs, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"sqlite:///{tmp_path}/no-store.db")
    from stages import report
    assert report.main(_argv(inputs, tmp_path / "reports", tmp_path / "headline.json")) == 0
    out = capsys.readouterr().out
    assert "tables.md" in out and "claims.md" in out and "figures" in out
    assert f"file://{(tmp_path / 'reports' / 'index.html').resolve()}" in out
    assert "/<shift>-<method>-<seed>/pictures/" in out
    assert "mlflow ui" in out
    assert "not run yet: 3 evaluations" in out


def _chromium() -> str | None:
    return shutil.which("chromium") or shutil.which("chromium-browser") or shutil.which("google-chrome")


def test_page_renders_in_chromium(runs, tmp_path):
    browser = _chromium()
    if browser is None:
        pytest.skip("chromium is not installed (apt-get install chromium)")
    page = runs[0] / "index.html"
    proc = subprocess.run([browser, "--headless", "--disable-gpu", "--no-sandbox", f"--user-data-dir={tmp_path}",
                           "--host-resolver-rules=MAP * ~NOTFOUND", "--dump-dom", page.resolve().as_uri()],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    dom = proc.stdout
    assert dom.count("<table") >= 5
    assert "Day → Night — paper: Table 1, left" in dom
    assert "The paper's claims, tested" in dom
    assert dom.count("data:image/png;base64,") == 3 and dom.count("data:image/jpeg;base64,") == 3
