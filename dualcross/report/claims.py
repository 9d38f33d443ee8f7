"""The paper's claims, each tested by a comparison of this pipeline's runs, with a verdict.

A comparison "A beats B" on a shift and class is the mean over seeds of the paired difference
A - B of target-val IoU (the same seed's runs of both methods; seed s of every method shares its
teacher and data order), with the half-width of its 95 % interval (Student t, n - 1 degrees of
freedom). Its verdict:

* **holds**: the whole interval is above 0;
* **does not hold**: the whole interval is below 0;
* **inconclusive**: the interval contains 0 (or there is one seed, so no interval).

A claim made of several comparisons holds when all of them hold, does not hold when any of them
does not, and is inconclusive otherwise. A claim of no effect (C2: L_dp alone does not help) is
the mirror image: a comparison holds when the whole interval of the gain is below 0, does not hold
when it is above 0, and an interval that contains 0 is inconclusive there too (no detectable gain
at n seeds is not evidence of none). A comparison over fewer seeds than params list (a seed of one
side not run) says so beside its difference. A difference between two shifts' gains (claim C4) uses
Welch's interval for the difference of two independent means. A claim whose runs are not in the
pipeline says "not run" and what it needs. Nothing here is tuned: the verdicts are what the runs
give.

Each claim also records how many of its comparisons have an interval (``tests``) and how many of
them would exclude 0 by chance if no method differed from another (``by_chance``: 5 % of them).
C1 makes 70 comparisons when every baseline ran (50 without MonoLayout and OFT, which need
``tables: baselines``), so about 3.5 (2.5) of its intervals leave 0 by chance alone; a claim verdict
that rests on one or two comparisons out of many is weak evidence, and the report says so beside
it rather than changing the rule (Bonferroni at n = 3 seeds would need a t quantile near 37).
"""
from __future__ import annotations

import math

from dualcross.report.results import Lookup, mean_ci

HOLDS, FAILS, UNSURE, NOT_RUN = "holds", "does not hold", "inconclusive", "not run"
MAIN_SHIFTS = ("day2night", "dry2rain", "boston2singapore", "nuscenes2lyft")
SHIFT_CLASSES = {"nuscenes2lyft": ("vehicle",), "lyft2nuscenes": ("vehicle",)}
BASELINES = ("lss", "wide_aug", "vanilla_da", "depth_supv_da", "input_fusion_teacher", "monolayout", "oft")


def classes_of(shift: str) -> tuple[str, ...]:
    return SHIFT_CLASSES.get(shift, ("vehicle", "road", "lane"))


def verdict(mean: float, ci: float | None) -> str:
    if ci is None:
        return UNSURE
    if mean - ci > 0:
        return HOLDS
    if mean + ci < 0:
        return FAILS
    return UNSURE


def combine(verdicts: list[str]) -> str:
    if not verdicts or all(v == NOT_RUN for v in verdicts):
        return NOT_RUN
    if FAILS in verdicts:
        return FAILS
    if all(v == HOLDS for v in verdicts):
        return HOLDS
    return UNSURE


def paired(lookup: Lookup, shift: str, cls: str, a: str, b: str) -> dict:
    """The comparison "a beats b" on a shift and class (module docstring)."""
    sa, sb = lookup.seeds(shift, a, cls), lookup.seeds(shift, b, cls)
    seeds = sorted(set(sa) & set(sb))
    base = {"shift": shift, "class": cls, "a": a, "b": b, "seeds": seeds}
    if not seeds:
        missing = [m for m, s in ((a, sa), (b, sb)) if not s]
        return {**base, "n": 0, "mean": None, "ci95": None, "verdict": NOT_RUN,
                "missing": missing}
    diffs = [sa[s] - sb[s] for s in seeds]
    mean, ci = mean_ci(diffs)
    return {**base, "n": len(seeds), "diffs": [round(d, 3) for d in diffs], "mean": round(mean, 3),
            "ci95": None if ci is None else round(ci, 3), "verdict": verdict(mean, ci)}


def welch(first: dict, second: dict) -> dict:
    """The comparison "first's mean difference exceeds second's" (independent samples)."""
    base = {"first": first, "second": second}
    if first["verdict"] == NOT_RUN or second["verdict"] == NOT_RUN:
        return {**base, "mean": None, "ci95": None, "verdict": NOT_RUN}
    x, y = first["diffs"], second["diffs"]
    if len(x) < 2 or len(y) < 2:
        return {**base, "mean": round(first["mean"] - second["mean"], 3), "ci95": None, "verdict": UNSURE}
    from scipy.stats import t

    def var(v):
        m = sum(v) / len(v)
        return sum((e - m) ** 2 for e in v) / (len(v) - 1)
    va, vb = var(x) / len(x), var(y) / len(y)
    se = math.sqrt(va + vb)
    dof = (va + vb) ** 2 / ((va ** 2 / (len(x) - 1) + vb ** 2 / (len(y) - 1)) or 1e-12)
    mean = first["mean"] - second["mean"]
    ci = float(t.ppf(0.975, dof)) * se if se > 0 else 0.0
    return {**base, "mean": round(mean, 3), "ci95": round(ci, 3), "dof": round(dof, 2),
            "verdict": verdict(mean, ci)}


def not_run(cid: str, statement: str, table: str, needs: str) -> dict:
    return {"id": cid, "statement": statement, "paper_table": table, "comparisons": [], "verdict": NOT_RUN,
            "needs": needs}


def evaluate_claims(lookup: Lookup, context: dict) -> list[dict]:
    """Every claim with its comparisons and verdict (module docstring)."""
    claims = []

    c1 = [paired(lookup, shift, cls, "dualcross", base) for shift in MAIN_SHIFTS for cls in classes_of(shift)
          for base in BASELINES]
    ran = [c for c in c1 if c["verdict"] != NOT_RUN]
    claims.append({"id": "C1", "statement": "DualCross beats every baseline on the target of each shift",
                   "paper_table": "Tables 1-3: day→night, dry→rain, Boston→Singapore, nuScenes→Lyft",
                   "comparisons": c1,
                   "verdict": combine([c["verdict"] for c in ran]),
                   "note": "baselines without runs (MonoLayout and OFT need tables: baselines) are left out of the verdict"
                   if len(ran) < len(c1) else None})

    c2 = []
    for shift in ("day2night", "boston2singapore", "dry2rain", "nuscenes2lyft"):
        comp = paired(lookup, shift, "vehicle", "lss_dp", "lss")
        # the claim is "no gain": L_dp's gain above 0 refutes it, below 0 supports it, and an
        # interval containing 0 stays inconclusive (module docstring)
        mirror = {HOLDS: FAILS, FAILS: HOLDS}
        c2.append({**comp, "verdict": mirror.get(comp["verdict"], comp["verdict"])})
    claims.append({"id": "C2", "statement": "Naive LiDAR depth supervision alone (LSS + L_dp, no DA, no teacher) "
                   "does not help: on no shift is it better than LSS (vehicle)",
                   "paper_table": "appendix table of naive LiDAR supervision under other shifts; Table 4, component "
                   "ablation, row 2", "comparisons": c2,
                   "verdict": combine([c["verdict"] for c in c2]),
                   "note": "a comparison holds when the whole interval of the gain lss_dp − lss lies below 0, does "
                           "not hold when it lies above 0, and is inconclusive when it contains 0 (tables: "
                           "ablation_modules for day→night, naive_lidar_supervision for the other shifts)"})

    steps = (("wide augmentation", "wide_aug", "lss"), ("adversarial DA", "vanilla_da", "wide_aug"),
             ("depth supervision", "depth_supv_da", "vanilla_da"), ("LiDAR teacher", "dualcross", "depth_supv_da"))
    c3 = [{**paired(lookup, "day2night", "vehicle", a, b), "module": name} for name, a, b in steps]
    claims.append({"id": "C3", "statement": "Each module adds (day→night, vehicle): wide augmentation, adversarial "
                   "DA, depth supervision, LiDAR teacher", "paper_table": "Table 4: component ablation, day→night",
                   "comparisons": c3, "verdict": combine([c["verdict"] for c in c3])})

    # Table 7's own rows (tables: different_domain_gaps) give both halves of the claim; the main
    # tables' Depth-Supv DA - Vanilla DA (depth supervision without the teacher) is a third test
    c4_parts = (("depth supervision (Table 7: LiDAR teacher feature + depth − LiDAR teacher feature)",
                 "dualcross", "dualcross_no_dp"),
                ("mid-layer alignment (Table 7: alignment at mid + final − at the final layer only)",
                 "dualcross", "dualcross_d1"),
                ("depth supervision without the teacher (Table 1: Depth-Supv DA − Vanilla DA)",
                 "depth_supv_da", "vanilla_da"))
    c4 = [{"part": f"{name}, on day→night minus on dry→rain",
           **welch(*[paired(lookup, shift, "vehicle", a, b) for shift in ("day2night", "dry2rain")])}
          for name, a, b in c4_parts]
    ran = [c["verdict"] for c in c4 if c["verdict"] != NOT_RUN]
    claims.append({"id": "C4", "statement": "Depth supervision and mid-layer alignment help day→night more than "
                   "dry→rain (vehicle)", "paper_table": "Table 7: the designs on day→night against dry→rain",
                   "comparisons": c4, "verdict": combine(ran),
                   "note": "each part is the gain on day→night minus the gain on dry→rain (Welch's interval); "
                           "parts not run are left out of the verdict (the Table 7 parts need tables: "
                           "different_domain_gaps)" if len(ran) < len(c4) else
                           "each part is the gain on day→night minus the gain on dry→rain (Welch's interval)"})

    c5 = [paired(lookup, "day2night", cls, "dualcross", f"dualcross_dp_{kind}") for kind in ("majority", "random", "softmax")
          for cls in classes_of("day2night")]
    claims.append({"id": "C5", "statement": "The point-number distribution is the best depth ground truth for L_dp "
                   "(DualCross against its majority, random-point and softmax variants, day→night)",
                   "paper_table": "the depth-supervision table, upper block: depth ground-truth signal",
                   "comparisons": c5, "verdict": combine([c["verdict"] for c in c5]),
                   "note": "the variants change the student's L_dp target only; the LiDAR teacher keeps the "
                           "point-number input (tables: depth_supervision)"})
    c6 = [paired(lookup, "day2night", cls, "dualcross", "dualcross_soft_label") for cls in classes_of("day2night")]
    claims.append({"id": "C6", "statement": "Feature supervision from the teacher beats soft labels (distilled "
                   "BEV logits), day→night", "paper_table": "the depth-supervision table, lower block: "
                   "LiDAR-Teacher supervision signal", "comparisons": c6,
                   "verdict": combine([c["verdict"] for c in c6]), "note": "tables: teacher_supervision"})
    from dualcross.report.results import density_method
    density = context.get("density") or {"default": 3, "sweeps": [1, 2, 3, 4, 5]}
    dense, sparse = max(density["sweeps"]), min(density["sweeps"])
    c7 = [paired(lookup, "day2night", cls, density_method("dualcross", dense, density["default"]),
                 density_method("dualcross", sparse, density["default"])) for cls in classes_of("day2night")]
    claims.append({"id": "C7", "statement": f"Denser LiDAR helps the student: DualCross trained with {dense} aggregated "
                   f"sweeps beats DualCross with {sparse} (day→night)", "paper_table": "the figure of the LiDAR-sweep "
                   "ablation", "comparisons": c7, "verdict": combine([c["verdict"] for c in c7]),
                   "note": "tables: lidar_density"})
    c8 = [paired(lookup, "boston2singapore", cls, "progressive_da", "vanilla_da") for cls in classes_of("boston2singapore")]
    claims.append({"id": "C8", "statement": "Progressive DA beats vanilla DA under the mixed shift (Boston→Singapore)",
                   "paper_table": "Table 5: mixed domain gap, Boston→Singapore", "comparisons": c8,
                   "verdict": combine([c["verdict"] for c in c8]), "note": "tables: mixed_domain"})

    c9 = [paired(lookup, shift, cls, "vanilla_da", "bn_adapt") for shift in MAIN_SHIFTS for cls in classes_of(shift)]
    ran9 = [c for c in c9 if c["verdict"] != NOT_RUN]
    claims.append({"id": "C9", "statement": "(this pipeline's) The adversarial gain exceeds the BN-adaptation control: "
                   "Vanilla DA beats BN adaptation alone on every shift and class", "paper_table": None,
                   "comparisons": c9, "verdict": combine([c["verdict"] for c in ran9]),
                   "note": "comparisons not run (a shift or method left out of params) are left out of the verdict"
                   if ran9 and len(ran9) < len(c9) else None})
    seeds = list(context.get("seeds") or [])
    for claim in claims:
        for comp in claim["comparisons"]:
            for part in (comp.get("first"), comp.get("second"), comp):
                if part and part.get("seeds") and seeds and len(part["seeds"]) < len(seeds):
                    part["seeds_not_run"] = [s for s in seeds if s not in part["seeds"]]
        claim.setdefault("note", None)
        claim.setdefault("needs", None)
        claim.update(multiplicity(claim["comparisons"]))
    return claims


CHANCE = 0.05  # the two-sided miss rate of a 95 % interval


def multiplicity(comparisons: list[dict]) -> dict:
    """How many comparisons have an interval, their verdicts, and how many would leave 0 by chance
    (module docstring)."""
    tested = [c for c in comparisons if c.get("ci95") is not None and c["verdict"] != NOT_RUN]
    counts = {v: sum(c["verdict"] == v for c in tested) for v in (HOLDS, FAILS, UNSURE)}
    return {"tests": len(tested), "tested_verdicts": counts, "by_chance": round(CHANCE * len(tested), 2)}


def chance_line(claim: dict) -> str | None:
    """One sentence on multiplicity, for claims.md and the results page; None below 2 tests."""
    k = claim.get("tests", 0)
    if k < 2:
        return None
    c = claim["tested_verdicts"]
    h, f, u = c[HOLDS], c[FAILS], c[UNSURE]
    return (f"Of its {k} comparisons with an interval, {h} hold{'s' * (h == 1)}, {f} "
            f"{'does' if f == 1 else 'do'} not hold and {u} {'is' if u == 1 else 'are'} inconclusive. If no method "
            f"differed, each would leave 0 with probability {CHANCE:.0%}, so about "
            f"{claim['by_chance']:g} of them would come out holds or does not hold by chance alone")


def _fmt(c: dict) -> str:
    if c.get("mean") is None:
        return "not run"
    if c.get("seeds_not_run"):
        seeds = ", ".join(map(str, c["seeds_not_run"]))
        spread = "no interval" if c.get("ci95") is None else f"± {c['ci95']:.1f}"
        return f"{c['mean']:+.1f}{':' if c.get('ci95') is None else ''} {spread} (n = {c['n']}: seed {seeds} not run)"
    if c.get("ci95") is None:
        return f"{c['mean']:+.1f}, n = {c['n']}: no interval" if "n" in c else f"{c['mean']:+.1f}: no interval"
    return f"{c['mean']:+.1f} ± {c['ci95']:.1f}"


def comparison_rows(claim: dict) -> list[tuple[str, str, str, int]]:
    """(label, difference, verdict, indent level) per row of a claim's comparison table: shared by
    claims.md and the results page."""
    rows = []
    for comp in claim["comparisons"]:
        if "first" in comp:
            rows.append((comp["part"], _fmt(comp), comp["verdict"], 0))
            for side in ("first", "second"):
                s = comp[side]
                rows.append((f"{s['shift']}: {s['a']} − {s['b']}, {s['class']}", _fmt(s), s["verdict"], 1))
            continue
        label = f"{comp['shift']} {comp['class']}: {comp['a']} − {comp['b']}"
        if comp.get("module"):
            label = f"+ {comp['module']}: {label}"
        rows.append((label, _fmt(comp), comp["verdict"], 0))
    return rows


def claims_intro(context: dict) -> str:
    seeds = context.get("seeds", [])
    return (f"Each comparison is the mean over seeds ({', '.join(map(str, seeds))}; n = {len(seeds)}) of the "
            "paired difference in target-val IoU (percentage points) ± the half-width of its 95 % interval "
            "(Student t). A comparison **holds** when its interval lies above 0, **does not hold** when it lies "
            "below 0, and is **inconclusive** when it contains 0. A claim holds when all its comparisons hold and "
            "does not hold when any does not. Verdicts are reported as they come out; nothing was tuned on target "
            "val.")


def render_claims(claims: list[dict], context: dict) -> str:
    lines = ["# The paper's claims, tested", "", claims_intro(context), "",
             "| claim | statement | verdict |", "|---|---|---|"]
    for c in claims:
        lines.append(f"| {c['id']} | {c['statement']} | **{c['verdict']}** |")
    for c in claims:
        lines += ["", f"## {c['id']}: {c['statement']}", "",
                  f"Paper: {c['paper_table'] or '— not in the paper'}. Verdict: **{c['verdict']}**."]
        if c.get("needs"):
            lines += ["", f"Not run: needs {c['needs']}."]
        if c.get("note"):
            lines += ["", f"Note: {c['note']}."]
        if chance := chance_line(c):
            lines += ["", f"Multiplicity: {chance}."]
        if not c["comparisons"]:
            continue
        lines += ["", "| comparison | difference, pp | verdict |", "|---|---|---|"]
        for label, diff, verdict_, indent in comparison_rows(c):
            lines.append(f"| {'&nbsp;&nbsp;' * indent}{label} | {diff} | {verdict_} |")
    return "\n".join(lines) + "\n"
