"""Domain splits by rules, not lists (paper appendix A; reference-code.md section 2).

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

On real nuScenes the ``nuscenes`` domain uses the devkit's official train/val split (700/150); on
the synthetic world it uses the block rule.
"""
from __future__ import annotations

from dataclasses import dataclass, field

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


SHIFTS = {
    "day2night": Shift("day2night", "day", "night"),
    "dry2rain": Shift("dry2rain", "dry", "rain"),
    "boston2singapore": Shift("boston2singapore", "boston", "singapore", phases=("singapore_day",)),
    "nuscenes2lyft": Shift("nuscenes2lyft", "nuscenes", "lyft"),
    "lyft2nuscenes": Shift("lyft2nuscenes", "lyft", "nuscenes"),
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


def split_domain(scenes: list[SceneInfo], domain: str, official: dict[str, list[str]] | None,
                 real: bool) -> tuple[list, list]:
    names = members(scenes, domain)
    if domain == "nuscenes" and official is not None:
        present = set(names)
        return sorted(n for n in official["train"] if n in present), sorted(n for n in official["val"] if n in present)
    return block_split(names, domain, real)


def build_manifest(scenes: list[SceneInfo], shift: Shift, hold_out_source_val: bool,
                   official: dict[str, list[str]] | None = None, real: bool = False) -> Manifest:
    """The splits of one shift. ``official`` is the devkit's {train, val} scene lists (real data);
    ``real`` selects the official lists' tail rule (module docstring)."""
    src_train, src_val = split_domain(scenes, shift.source, official, real)
    if not hold_out_source_val:
        src_train = sorted(src_train + src_val) if shift.source != "nuscenes" or official is None else src_train
    tgt_train, tgt_val = split_domain(scenes, shift.target, official, real)
    phases = {}
    for phase in shift.phases:
        p_train, p_val = split_domain(scenes, phase, official, real)
        phases[phase] = {"target_train": p_train, "target_val": p_val}
    return Manifest(shift.name, shift.source, shift.target, src_train, src_val, tgt_train, tgt_val, phases)


# The paper's counts on real nuScenes v1.0-trainval and Lyft (appendix A; reference-code.md 2).
EXPECTED_REAL = {
    "boston": (350, 117), "singapore": (287, 96), "night": (74, 25), "rain": (124, 41),
    "singapore_day": (214, 70), "nuscenes": (700, 150), "lyft": (132, 48),
}
EXPECTED_REAL_TOTAL = {"day": 751, "dry": 685, "boston": 467, "singapore": 383, "night": 99, "rain": 165}


def check_real_counts(scenes: list[SceneInfo], official: dict[str, list[str]] | None) -> list[str]:
    """Problems (empty when fine) comparing the rule-built splits of real data with the paper."""
    problems = []
    datasets = {s.dataset for s in scenes}
    for domain, (n_train, n_val) in EXPECTED_REAL.items():
        if ("lyft" if domain == "lyft" else "nuscenes") not in datasets:
            continue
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
