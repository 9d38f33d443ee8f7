"""scripts/constraints.txt pins the environment that every output hash depends on: the world's JPEG
and PNG bytes come from OpenCV and Pillow, its geometry from numpy, and a fresh install without
exact pins takes whatever release is newest that day."""
import re
from importlib import metadata
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CONSTRAINTS = REPO / "scripts" / "constraints.txt"
NOT_FROZEN = {"pip", "setuptools", "wheel", "distribute", "dualcross"}   # pip freeze leaves these out


def canonical(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def pins(text: str) -> dict[str, str]:
    out = {}
    for n, line in enumerate(text.splitlines(), 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        name, sep, version = line.partition("==")
        if not sep or not version or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", name.strip()):
            raise ValueError(f"{CONSTRAINTS.name} line {n}: expected name==version, got {line!r}")
        out[canonical(name)] = version.strip()
    return out


def requirement_names(dist: str) -> set[str]:
    """The names a distribution requires unconditionally or through extras we install ([test])."""
    names = set()
    for req in metadata.requires(dist) or []:
        spec, _, marker = req.partition(";")
        if marker and "extra" in marker and "test" not in marker:
            continue
        names.add(canonical(re.split(r"[\s<>=!~\[(;]", spec.strip(), maxsplit=1)[0]))
    return names


def test_pins_parse_and_refuse_a_loose_line():
    assert pins("# a comment\nnumpy==2.4.6\nOpenCV_python.headless==4.14.0.94  # why\n") == {
        "numpy": "2.4.6", "opencv-python-headless": "4.14.0.94"}
    with pytest.raises(ValueError, match="line 1: expected name==version, got 'numpy>=2'"):
        pins("numpy>=2\n")


def test_the_installed_environment_is_the_pinned_one():
    pinned = pins(CONSTRAINTS.read_text())
    installed = {canonical(d.metadata["Name"]): d.version for d in metadata.distributions()}
    differs = sorted(f"{name} {installed[name]} (pinned {version})" for name, version in pinned.items()
                     if name in installed and installed[name] != version)
    assert not differs, ("installed versions differ from scripts/constraints.txt (re-run bash scripts/install.sh, "
                         "or re-freeze the file after a deliberate upgrade): " + ", ".join(differs))


def test_every_dependency_of_the_project_is_pinned():
    pinned = pins(CONSTRAINTS.read_text())
    try:
        wanted = requirement_names("dualcross")
    except metadata.PackageNotFoundError:
        pytest.skip("dualcross is not installed (bash scripts/install.sh installs it)")
    # the closure over what is installed: a dependency of a dependency changes bytes just as well
    seen, todo = set(), list(wanted | {"nuscenes-devkit", "lyft-dataset-sdk"})
    while todo:
        name = todo.pop()
        if name in seen or name in NOT_FROZEN:
            continue
        seen.add(name)
        try:
            todo.extend(requirement_names(name) - seen)
        except metadata.PackageNotFoundError:
            pass   # an optional or platform-only requirement that is not installed here
    installed = {canonical(d.metadata["Name"]) for d in metadata.distributions()}
    missing = sorted(name for name in seen if name in installed and name not in pinned)
    assert not missing, f"installed dependencies without a pin in scripts/constraints.txt: {', '.join(missing)}"
