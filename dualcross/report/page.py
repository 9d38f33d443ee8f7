"""The results page, ``reports/index.html``: one self-contained, offline HTML file.

It holds a header (profile, dataset, seeds, shifts, methods, a digest of the params the report
read and one of the evaluation metrics it was built from), every table of tables.md (rendered
from the same :class:`dualcross.report.results.Document`, not from the markdown), the claims and
their verdicts, and per shift the loss and IoU figures and a few prediction pictures.

Offline by construction: the CSS is inline, every image is a ``data:`` URI, there is no script,
no external font, stylesheet or link; the only ``href`` s are ``#anchors`` within the page.

The page is a DVC output, and a DVC output must be a pure function of the stage's inputs (the
same inputs give the same bytes, so ``dvc status`` and the run cache can trust its hash): so it
holds no wall-clock date, no git commit, no host name and no absolute path. What it was built
from is said by the digests of its inputs instead.
"""
from __future__ import annotations

import base64
import html
import re
from pathlib import Path

from dualcross.report.claims import FAILS, HOLDS, NOT_RUN, UNSURE, chance_line, claims_intro, comparison_rows
from dualcross.report.figures import Shown
from dualcross.report.results import SHIFT_NAMES, Document, Table

VERDICT_CLASS = {HOLDS: "v-holds", FAILS: "v-fails", UNSURE: "v-unsure", NOT_RUN: "v-notrun"}

CSS = """
:root { --fg: #1b1f24; --muted: #57606a; --line: #d0d7de; --head: #f3f5f7; --ours: #0b5394;
        --paper: #444; }
* { box-sizing: border-box; }
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; color: var(--fg);
       margin: 0 auto; padding: 0 24px 48px; max-width: 1400px; }
header { border-bottom: 2px solid var(--line); margin-bottom: 12px; padding-top: 8px; }
h1 { font-size: 26px; margin: 16px 0 4px; }
h2 { font-size: 21px; margin: 36px 0 8px; border-bottom: 1px solid var(--line); padding-bottom: 4px; }
h3 { font-size: 17px; margin: 26px 0 6px; }
p { margin: 6px 0 10px; max-width: 1100px; }
code { font: 13px/1.3 ui-monospace, SFMono-Regular, Menlo, Consolas, monospace; background: #f0f2f4;
       padding: 1px 4px; border-radius: 3px; overflow-wrap: anywhere; }
nav { margin: 10px 0 14px; }
nav a { margin-right: 14px; white-space: nowrap; }
a { color: #0969da; text-decoration: none; }
table { border-collapse: collapse; margin: 8px 0 16px; font-size: 13.5px; }
th, td { border: 1px solid var(--line); padding: 4px 8px; vertical-align: top; }
th { background: var(--head); text-align: left; font-weight: 600; }
td.ours, td.paper, td.num { text-align: right; white-space: nowrap; font-variant-numeric: tabular-nums; }
td.ours { color: var(--ours); font-weight: 600; }
td.ours code { font-weight: 400; }
td.paper { color: var(--paper); }
td.blank { color: #8c959f; text-align: center; }
td.not_implemented, td.not_configured, td.not_run { font-size: 12px; max-width: 260px; }
.c { padding: 1px 6px; font-size: 12.5px; }
.not_implemented { background: #f2f2f2; color: #6e7781; }
.not_configured { background: #fff6e0; color: #7a5300; }
.not_run { background: #e8f1ff; color: #0a3069; }
th.ours { color: var(--ours); }
table.meta td:first-child { font-weight: 600; background: var(--head); white-space: nowrap; }
table.meta td { font-size: 14px; }
.verdict { display: inline-block; padding: 1px 8px; border-radius: 10px; font-weight: 600; font-size: 12.5px;
           white-space: nowrap; }
.v-holds { background: #dafbe1; color: #116329; border: 1px solid #4ac26b; }
.v-fails { background: #ffebe9; color: #a40e26; border: 1px solid #ff8182; }
.v-unsure { background: #fff8c5; color: #7d4e00; border: 1px solid #d4a72c; }
.v-notrun { background: #f0f2f4; color: #57606a; border: 1px solid #d0d7de; }
details { margin: 6px 0 14px; }
summary { cursor: pointer; font-weight: 600; }
figure { margin: 10px 0 22px; }
figure img { max-width: 100%; height: auto; border: 1px solid var(--line); }
figcaption { color: var(--muted); font-size: 13.5px; margin-top: 4px; max-width: 1100px; }
.note { color: #7a5300; background: #fff6e0; border-left: 4px solid #d4a72c; padding: 6px 10px; }
.legend span { margin-right: 12px; }
"""


def inline(text: str) -> str:
    """The inline markdown of the tables' texts (`code`, **bold**) as escaped HTML."""
    out = html.escape(text, quote=False)
    out = re.sub(r"`([^`]+)`", r"<code>\1</code>", out)
    return re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", out)


def esc(text: object) -> str:
    return html.escape(str(text), quote=True)


def data_uri(path: Path) -> str:
    mime = "image/jpeg" if Path(path).suffix.lower() in (".jpg", ".jpeg") else "image/png"
    return f"data:{mime};base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def html_table(table: Table) -> str:
    head = "".join(f'<th class="{"ours" if "this pipeline" in h else ""}">{inline(h)}</th>' for h in table.header)
    rows = []
    for row in table.rows:
        cells = []
        for i, cell in enumerate(row):
            tag = "th" if i == 0 and cell.kind == "label" else "td"
            cls = "" if cell.kind == "label" else f' class="{esc(cell.kind)}"'
            cells.append(f"<{tag}{cls}>{inline(cell.text)}</{tag}>")
        rows.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table>\n<thead><tr>{head}</tr></thead>\n<tbody>\n" + "\n".join(rows) + "\n</tbody>\n</table>"


def render_tables(doc: Document) -> str:
    parts = [f'<section id="tables">\n<h2>{inline(doc.title)}</h2>']
    parts += [f"<p>{inline(p)}</p>" for p in doc.intro]
    parts.append('<p class="legend">Empty cells of this pipeline: '
                 '<span class="c not_implemented">not implemented</span> '
                 '<span class="c not_configured">not configured</span> <span class="c not_run">not run yet</span></p>')
    for section in doc.sections:
        parts.append(f'<h3 id="{esc(section.id)}">{inline(section.title)}</h3>')
        for block in section.blocks:
            parts.append(html_table(block) if isinstance(block, Table) else f"<p>{inline(block)}</p>")
    parts.append("</section>")
    return "\n".join(parts)


def verdict_badge(verdict: str) -> str:
    return f'<span class="verdict {VERDICT_CLASS.get(verdict, "v-notrun")}">{esc(verdict)}</span>'


def render_claims_html(claims: list[dict], context: dict) -> str:
    parts = ['<section id="claims">', "<h2>The paper's claims, tested</h2>", f"<p>{inline(claims_intro(context))}</p>",
             "<table>", "<thead><tr><th>claim</th><th>statement</th><th>paper</th><th>verdict</th></tr></thead>",
             "<tbody>"]
    for c in claims:
        parts.append(f'<tr><th><a href="#claim-{esc(c["id"])}">{esc(c["id"])}</a></th><td>{inline(c["statement"])}</td>'
                     f'<td>{inline(c["paper_table"] or "— not in the paper")}</td>'
                     f'<td>{verdict_badge(c["verdict"])}</td></tr>')
    parts += ["</tbody>", "</table>"]
    for c in claims:
        parts.append(f'<h3 id="claim-{esc(c["id"])}">{esc(c["id"])}: {inline(c["statement"])} '
                     f'{verdict_badge(c["verdict"])}</h3>')
        parts.append(f"<p>Paper: {inline(c['paper_table'] or '— not in the paper')}.</p>")
        if c.get("needs"):
            parts.append(f"<p>Not run: needs {inline(c['needs'])}.</p>")
        if c.get("note"):
            parts.append(f"<p>Note: {inline(c['note'])}.</p>")
        if chance := chance_line(c):
            parts.append(f"<p>Multiplicity: {inline(chance)}.</p>")
        rows = comparison_rows(c)
        if not rows:
            continue
        counts = {}
        for _, _, v, indent in rows:
            if indent == 0:
                counts[v] = counts.get(v, 0) + 1
        tally = ", ".join(f"{n} {esc(v)}" for v, n in sorted(counts.items()))
        body = "\n".join(
            f'<tr><td>{"&nbsp;&nbsp;&nbsp;&nbsp;" * indent}{esc(label)}</td><td class="num">{esc(diff)}</td>'
            f"<td>{verdict_badge(v)}</td></tr>" for label, diff, v, indent in rows)
        opened = " open" if len(rows) <= 8 else ""
        top = sum(counts.values())
        parts.append(f"<details{opened}><summary>{top} comparison{'s' if top != 1 else ''}: {tally}</summary>\n"
                     "<table>\n"
                     "<thead><tr><th>comparison</th><th>difference, pp</th><th>verdict</th></tr></thead>\n"
                     f"<tbody>\n{body}\n</tbody>\n</table></details>")
    parts.append("</section>")
    return "\n".join(parts)


def render_figure(shown: Shown, alt: str) -> str:
    if shown.path is None:
        return f'<p class="note">{inline(shown.caption)}</p>'
    return (f'<figure><img src="{data_uri(shown.path)}" alt="{esc(alt)}">'
            f"<figcaption>{inline(shown.caption)}</figcaption></figure>")


def render_shift(shift: str, figures: list[Shown], pictures: list[Shown]) -> str:
    name = SHIFT_NAMES.get(shift, shift)
    parts = [f'<section id="shift-{esc(shift)}">', f"<h2>{esc(name)}: training, IoU and predictions</h2>"]
    for f in figures:
        what = "training loss curves" if f.kind == "loss" else "target-val IoU bars"
        parts.append(render_figure(f, f"{name}: {what}"))
    parts.append(f"<h3>Prediction pictures, {esc(name)}</h3>")
    for p in pictures:
        parts.append(render_figure(p, f"{name}: prediction picture"))
    parts.append("</section>")
    return "\n".join(parts)


def render_header(context: dict) -> str:
    seeds = list(context.get("seeds", []))
    rows = [
        ("project", "dualcross: a reproduction of DualCross, Cross-Modality Cross-Domain Adaptation for Monocular "
                    "BEV Perception, Man, Gui, Wang, IROS 2023"),
        ("profile", f"`{context.get('profile', '?')}`"),
        ("dataset", f"`{context.get('dataset', '?')}`"),
        ("seeds", f"{', '.join(map(str, seeds))}, n = {len(seeds)}"),
        ("shifts", ", ".join(f"`{s}`" for s in context.get("shifts", []))),
        ("methods", ", ".join(f"`{m}`" for m in context.get("methods", []))),
        ("params digest", f"`{context.get('params_digest') or 'not given'}`: sha256 of the resolved params the "
                          "report reads, equal to `sha256sum data/params/report.json`"),
        ("metrics digest", f"`{context.get('metrics_digest', '?')}`: sha256 of the `sha256sum` listing of the "
                           f"{context.get('evaluations', '?')} evaluation metrics files it was built from, sorted by "
                           f"name, of {context.get('evaluations_configured', '?')} configured"),
    ]
    body = "\n".join(f"<tr><td>{esc(k)}</td><td>{inline(v)}</td></tr>" for k, v in rows)
    nav = ['<a href="#tables">tables</a>', '<a href="#claims">claims</a>']
    nav += [f'<a href="#shift-{esc(s)}">{esc(SHIFT_NAMES.get(s, s))}</a>' for s in context.get("shifts", [])]
    return ("<header>\n<h1>DualCross reproduction: this pipeline's results</h1>\n"
            f'<table class="meta">\n{body}\n</table>\n'
            "<p>This page is rebuilt by <code>dvc repro report</code>, and <code>dvc status report</code> says "
            "whether it is stale. Every number of ours is also in <code>reports/results.json</code>, the tables in "
            "<code>reports/tables.md</code>, the claims in <code>reports/claims.md</code>.</p>\n"
            f"<nav>{' '.join(nav)}</nav>\n</header>")


def render_page(doc: Document, claims: list[dict], context: dict, figures: dict[str, list[Shown]],
                pictures: dict[str, list[Shown]]) -> str:
    """index.html (module docstring). ``context`` as for write_report plus "metrics_digest",
    "evaluations" (files found) and "evaluations_configured"."""
    # No date, commit or path here: the page is a DVC output, a pure function of its inputs.
    body = [render_header(context), "<main>", render_tables(doc), render_claims_html(claims, context)]
    for shift in context.get("shifts", []):
        body.append(render_shift(shift, figures.get(shift, []), pictures.get(shift, [])))
    for table in context.get("det_tables", ()):
        body.append(f'<section id="det-{esc(table)}"><h2>3D detection, {esc(table)}: box pictures</h2>\n'
                    + "\n".join(render_figure(p, f"{table}: detection picture") for p in pictures.get(f"det:{table}", []))
                    + "\n</section>")
    if figures.get("severity_dial"):
        body.append('<section id="severity-dial"><h2>The domain-shift dial</h2>\n'
                    + render_figure(figures["severity_dial"][0], "target-val IoU against the severity of the shift")
                    + "".join("\n" + render_figure(p, "a target-val sample through the dial")
                              for p in pictures.get("severity_dial", []))
                    + "\n</section>")
    if figures.get("lidar_density"):
        body.append('<section id="lidar-density"><h2>LiDAR density</h2>\n'
                    + render_figure(figures["lidar_density"][0], "target-val IoU against aggregated LiDAR sweeps")
                    + "\n</section>")
    body.append("</main>")
    return ("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n"
            f"<title>DualCross reproduction: results, profile {esc(context.get('profile', '?'))}</title>\n"
            f"<style>{CSS}</style>\n</head>\n<body>\n" + "\n".join(body) + "\n</body>\n</html>\n")

