"""Domain splits by rules, not lists (paper appendix A; docs/official-code.md §2).

Domains of a scene:

* ``night`` / ``rain``: a case-insensitive substring of the scene description (the recipe of
  nuscenes-devkit issue #124); ``day`` = not night, ``dry`` = not rain;
* ``boston`` / ``singapore``: ``log.location`` starts with ``boston`` / ``singapore``;
  ``singapore_day`` = singapore and day;
* ``nuscenes`` / ``lyft``: the dataset the scene comes from.

Target train/val division (the rule the official lists follow): sort the domain's scene names,
walk them in blocks of 8, the first 6 of each block go to train and the last 2 to val. The
incomplete last block (``tail``) was split ad hoc in the official lists: its last ``TAIL_VAL``
scenes go to val (night, rain, boston: 1; singapore: 2; singapore_day: 0; lyft: all 4). With
these, real nuScenes gives the paper's counts, which :func:`check_real_counts` enforces.

On real nuScenes the ``nuscenes`` domain uses the devkit's official train/val split (700/150, or
mini_train/mini_val on v1.0-mini).

**The synthetic world departs from the block rule.** It writes its own train/val scene lists
(``world_split.json``, like the devkit's official split), and every domain's train/val division
is its members in those lists. The world drives its val scenes in a held-out region of each map
(dualcross.world), so the block rule, which ignores where a scene was driven, would put val
scenes on streets that training scenes cover.

**Phases** (progressive adaptation) are cut from the target's parts: a phase's train scenes are
its members in the target's train part, its val scenes its members in the target's val part, so
no phase ever trains on a target-val scene. :func:`validate_manifest` checks every manifest.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field

BLOCK, BLOCK_TRAIN = 8, 6
TAIL_VAL = {"night": 1, "rain": 1, "boston": 1, "singapore": 2, "singapore_day": 0, "lyft": 4,
            "nuscenes": 1, "day": 1, "dry": 1}


@dataclass(frozen=True)
class SceneInfo:
    name: str
    description: str
    location: str
    dataset: str                  # nuscenes | lyft
    token: str = ""


def domains_of(scene: SceneInfo) -> set[str]:
    desc = scene.description.lower()
    out = {scene.dataset}
    out.add("night" if "night" in desc else "day")
    out.add("rain" if "rain" in desc else "dry")
    if scene.dataset == "nuscenes":
        if scene.location.startswith("boston"):
            out.add("boston")
        elif scene.location.startswith("singapore"):
            out.add("singapore")
            if "day" in out:
                out.add("singapore_day")
    return out


def members(scenes: list[SceneInfo], domain: str) -> list[str]:
    """Sorted scene names in a domain. Illumination, weather and city domains are nuScenes domains
    (the paper builds them from nuScenes descriptions), so Lyft scenes never join them."""
    dataset_domain = domain in ("nuscenes", "lyft")
    return sorted(s.name for s in scenes
                  if domain in domains_of(s) and (dataset_domain or s.dataset == "nuscenes"))


def block_split(names: list[str], domain: str, real: bool = True) -> tuple[list[str], list[str]]:
    """(train, val) by the official block rule (module docstring). ``real=False`` (the synthetic
    world, whose domains can be tiny) replaces the ad-hoc tail table by a plain rule that keeps
    a quarter of the tail, at least one scene, for val while train keeps at least one."""
    names = sorted(names)
    full = len(names) // BLOCK * BLOCK
    train, val = [], []
    for start in range(0, full, BLOCK):
        train += names[start:start + BLOCK_TRAIN]
        val += names[start + BLOCK_TRAIN:start + BLOCK]
    tail = names[full:]
    if real:
        n_val = min(TAIL_VAL.get(domain, 1), len(tail))
    else:
        n_val = max(1, round(len(tail) / 4)) if len(tail) >= 2 else 0
    train += tail[:len(tail) - n_val]
    val += tail[len(tail) - n_val:]
    return train, val


@dataclass(frozen=True)
class Shift:
    name: str
    source: str
    target: str
    phases: tuple[str, ...] = ()     # progressive target domains before the full target

    @property
    def same_domain(self) -> bool:
        """No domain shift (the modality-shift-only detection table): the target parts are empty
        and evaluation is on the source domain's val part."""
        return self.source == self.target


SHIFTS = {
    "day2night": Shift("day2night", "day", "night"),
    "dry2rain": Shift("dry2rain", "dry", "rain"),
    "boston2singapore": Shift("boston2singapore", "boston", "singapore", phases=("singapore_day",)),
    "nuscenes2lyft": Shift("nuscenes2lyft", "nuscenes", "lyft"),
    "lyft2nuscenes": Shift("lyft2nuscenes", "lyft", "nuscenes"),
    # the detection tables' shifts: Singapore -> Boston (the reverse of the segmentation city shift)
    # and no domain shift at all, nuScenes train -> nuScenes val (modality shift only)
    "singapore2boston": Shift("singapore2boston", "singapore", "boston"),
    "nuscenes_trainval": Shift("nuscenes_trainval", "nuscenes", "nuscenes"),
}


@dataclass
class Manifest:
    """Scene names of one shift. ``source_train`` is the whole source domain unless the source val
    scenes are held out; ``phase_*`` hold the progressive stages' target splits by domain name."""

    shift: str
    source: str
    target: str
    source_train: list[str]
    source_val: list[str]
    target_train: list[str]
    target_val: list[str]
    phases: dict[str, dict[str, list[str]]] = field(default_factory=dict)


def split_domain(scenes: list[SceneInfo], domain: str, lists: dict[str, list[str]] | None,
                 real: bool) -> tuple[list, list]:
    """(train, val) scene names of a domain. ``lists`` is {"train": [...], "val": [...]}: the
    world's split on synthetic data (used for every domain), the devkit's official split on real
    nuScenes (used for the ``nuscenes`` domain only); else the block rule. A member in neither
    list is an error naming it (a list that does not cover its dataset is not a split)."""
    names = members(scenes, domain)
    if lists is None or (real and domain != "nuscenes"):
        return block_split(names, domain, real)
    train, val = set(lists["train"]), set(lists["val"])
    unlisted = [n for n in names if n not in train and n not in val]
    if unlisted:
        where = "the world's split (world_split.json)" if not real else "the devkit's official split"
        raise ValueError(f"domain {domain}: {len(unlisted)} scene(s) are in neither the train nor the val "
                         f"list of {where}: {', '.join(unlisted[:10])}{' ...' if len(unlisted) > 10 else ''}")
    return sorted(n for n in names if n in train), sorted(n for n in names if n in val)


DATASET_DOMAINS = ("nuscenes", "lyft")


def dataset_of_domain(domain: str) -> str:
    """The dataset a domain's scenes come from (condition domains are nuScenes domains)."""
    return "lyft" if domain == "lyft" else "nuscenes"


def build_manifest(scenes: list[SceneInfo], shift: Shift, hold_out_source_val: bool,
                   lists: dict[str, list[str]] | None = None, real: bool = False) -> Manifest:
    """The splits of one shift (``lists``, ``real``: see split_domain).

    Source: with ``hold_out_source_val`` the source domain's train part (its val part is the
    source-val set). Without it (the paper), a condition domain (day, dry, boston, ...) trains on
    all its scenes and has no source-val set; a dataset domain (nuscenes, lyft) trains on its
    train part as the paper does (700 official nuScenes train scenes, 132 Lyft scenes)."""
    src_train, src_val = split_domain(scenes, shift.source, lists, real)
    if not hold_out_source_val and shift.source not in DATASET_DOMAINS:
        src_train, src_val = sorted(src_train + src_val), []
    if shift.same_domain:           # no target: evaluation is on source_val
        return Manifest(shift.name, shift.source, shift.target, src_train, src_val, [], [], {})
    tgt_train, tgt_val = split_domain(scenes, shift.target, lists, real)
    phases = {}
    for phase in shift.phases:
        inside = set(members(scenes, phase))
        phases[phase] = {"target_train": [n for n in tgt_train if n in inside],
                         "target_val": [n for n in tgt_val if n in inside]}
    return Manifest(shift.name, shift.source, shift.target, src_train, src_val, tgt_train, tgt_val, phases)


PARTS = ("source_train", "source_val", "target_train", "target_val")


def validate_manifest(manifest: Manifest | dict) -> list[str]:
    """Problems (empty when clean) of a shift's manifest: a scene in two of source_train /
    source_val / target_train / target_val, or a phase scene outside the target part it must be
    cut from (phase train in target_train, phase val in target_val)."""
    m = manifest if isinstance(manifest, dict) else asdict(manifest)
    problems = []
    parts = {p: set(m[p]) for p in PARTS}
    for i, a in enumerate(PARTS):
        for b in PARTS[i + 1:]:
            both = sorted(parts[a] & parts[b])
            if both:
                problems.append(f"{m['shift']}: {len(both)} scene(s) in both {a} and {b}: {', '.join(both[:10])}")
    for phase, split in m.get("phases", {}).items():
        for part, inside in (("target_train", "target_train"), ("target_val", "target_val")):
            outside = sorted(set(split[part]) - parts[inside])
            if outside:
                problems.append(f"{m['shift']}: phase {phase} {part} has {len(outside)} scene(s) outside the "
                                f"shift's {inside}: {', '.join(outside[:10])}")
    return problems


def region_problems(manifest: Manifest | dict, lists: dict[str, list[str]], locations: dict[str, str]) -> list[str]:
    """Problems (empty when clean) of a synthetic world's manifest: a training scene (source_train,
    target_train, a phase's target_train) that the world drove in a map's held-out val region, on
    a map where a val part of the manifest drives; or a val scene driven in a training region on a
    map where the manifest trains. Either puts training drives on the streets of validation
    drives. ``lists``: the world's {"train": [...], "val": [...]} (its world_split.json);
    ``locations``: {scene: map}."""
    m = manifest if isinstance(manifest, dict) else asdict(manifest)
    train_parts = {"source_train": m["source_train"], "target_train": m["target_train"],
                   **{f"phase {name} target_train": ph["target_train"] for name, ph in m.get("phases", {}).items()}}
    val_parts = {"source_val": m["source_val"], "target_val": m["target_val"],
                 **{f"phase {name} target_val": ph["target_val"] for name, ph in m.get("phases", {}).items()}}
    world_train, world_val = set(lists.get("train", [])), set(lists.get("val", []))
    train_maps = {locations.get(s) for names in train_parts.values() for s in names}
    val_maps = {locations.get(s) for names in val_parts.values() for s in names}
    problems = []
    for parts, kind, region, other_maps, other in ((train_parts, "val", world_val, val_maps, "validation"),
                                                  (val_parts, "train", world_train, train_maps, "training")):
        for part, names in parts.items():
            bad = sorted(s for s in names if s in region and locations.get(s) in other_maps)
            if bad:
                maps = sorted({locations[s] for s in bad})
                problems.append(f"{m['shift']}: {part} has {len(bad)} scene(s) the world drove in its {kind} region "
                                f"of {', '.join(maps)}, where {other} drives of this shift are: {', '.join(bad[:10])}")
    return problems


# The paper's counts on real nuScenes v1.0-trainval and Lyft (appendix A; docs/official-code.md §2).
EXPECTED_REAL = {
    "boston": (350, 117), "singapore": (287, 96), "night": (74, 25), "rain": (124, 41),
    "singapore_day": (214, 70), "nuscenes": (700, 150), "lyft": (132, 48),
}
EXPECTED_REAL_TOTAL = {"day": 751, "dry": 685, "boston": 467, "singapore": 383, "night": 99, "rain": 165}


def check_real_counts(scenes: list[SceneInfo], official: dict[str, list[str]] | None) -> list[str]:
    """Problems (empty when fine) comparing the rule-built splits of real data (nuScenes
    v1.0-trainval, Lyft train) with the paper's counts. Singapore-day is cut from Singapore's
    parts, as the progressive phase is (build_manifest)."""
    problems = []
    datasets = {s.dataset for s in scenes}
    for domain, (n_train, n_val) in EXPECTED_REAL.items():
        if ("lyft" if domain == "lyft" else "nuscenes") not in datasets:
            continue
        if domain == "singapore_day":
            sg_train, sg_val = split_domain(scenes, "singapore", official, real=True)
            inside = set(members(scenes, "singapore_day"))
            train, val = [n for n in sg_train if n in inside], [n for n in sg_val if n in inside]
        else:
            train, val = split_domain(scenes, domain, official, real=True)
        if (len(train), len(val)) != (n_train, n_val):
            problems.append(f"{domain}: rules give {len(train)}/{len(val)} train/val scenes, "
                            f"the paper has {n_train}/{n_val}")
    if "nuscenes" in datasets:
        for domain, total in EXPECTED_REAL_TOTAL.items():
            got = len(members(scenes, domain))
            if got != total:
                problems.append(f"{domain}: rules give {got} scenes, the paper has {total}")
    return problems
