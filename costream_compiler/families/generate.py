"""``costream family generate``: draw N variants of a family into ordinary task folders and
a ``family.json`` manifest of each variant's class labels and drawn numbers.

Variant ``i`` of seed ``S`` is drawn from ``numpy.random.default_rng([S, i])``: the same seed
gives the same files byte for byte, and the first N variants of a larger set are the N of a
smaller one. Folders are named ``<family>_<i:04d>`` (nothing in the name says what was
drawn). Everything is written into a temporary folder beside ``out`` and moved into place
at the end: a failure writes nothing.

**Seeds**: the tables we publish are drawn with seeds from :data:`PUBLISHED_SEED_MIN`
(10000) up, never used while debugging; debugging uses seeds 0-999.
"""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from costream_compiler.families.insertion import Variant
from costream_compiler.families.schema import Family, load_family

#: generator seeds of published tables start here (debugging uses 0-999)
PUBLISHED_SEED_MIN = 10000
DEBUG_SEED_MAX = 999
#: manifest file name in a generated set
MANIFEST = "family.json"


def _generator(spec: Family) -> Callable[[Any, np.random.Generator, str], Variant]:
    if spec.family == "insertion":
        from costream_compiler.families.insertion import generate
    elif spec.family == "placement":
        from costream_compiler.families.placement import generate  # type: ignore[assignment]
    else:
        from costream_compiler.families.pressing import generate  # type: ignore[assignment]
    return generate


def seed_use(seed: int) -> str:
    """``debug`` (0-999), ``published`` (>= 10000) or ``unassigned`` (anything else)."""
    if 0 <= seed <= DEBUG_SEED_MAX:
        return "debug"
    return "published" if seed >= PUBLISHED_SEED_MIN else "unassigned"


def shipped_families() -> dict[str, Path]:
    """The family descriptions shipped with costream (``families/*.yaml``), by name."""
    from costream_compiler.data import data_dir

    return {p.stem: p for p in sorted(data_dir("families").glob("*.yaml"))}


def resolve_family(arg: Path) -> Path:
    """``arg`` itself when it is a file, else the shipped family of that name."""
    if arg.is_file():
        return arg
    shipped = shipped_families()
    if arg.suffix == "" and arg.name in shipped and len(arg.parts) == 1:
        return shipped[arg.name]
    raise ValueError(f"{arg}: no such family description; shipped families: {', '.join(shipped)}")


def draw_variants(family_path: Path, seed: int, n: int) -> tuple[Family, list[Variant]]:
    """Load ``family_path`` (a file, or a shipped family's name; refused with located
    messages) and draw ``n`` variants."""
    family_path = resolve_family(family_path)
    if n < 1:
        raise ValueError(f"--tasks must be at least 1, got {n}")
    if seed < 0:
        raise ValueError(f"--seed must be 0 or more, got {seed}")
    spec = load_family(family_path)
    gen = _generator(spec)
    out = []
    for i in range(n):
        header = (
            f"# Drawn from {family_path.name} (family '{spec.family}'), seed {seed}, variant {i}.\n"
        )
        try:
            out.append(gen(spec, np.random.default_rng([seed, i]), header))
        except ValueError as e:
            raise ValueError(f"{family_path}: {e}") from None
    return spec, out


def write_set(
    family_path: Path, spec: Family, seed: int, variants: list[Variant], out: Path
) -> Path:
    """Write the variants' folders and the manifest into ``out`` (which must not exist or be
    an empty folder); returns the manifest's path."""
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise ValueError(f"{out}: exists and is not an empty folder; choose a new -o")
    if not out.parent.is_dir():
        raise ValueError(f"{out.parent}: folder does not exist")
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        entries = []
        for i, v in enumerate(variants):
            name = f"{spec.family}_{i:04d}"
            (tmp / name).mkdir()
            for fname, text in v.files.items():
                (tmp / name / fname).write_text(text)
            entries.append(
                {
                    "task": name,
                    "index": i,
                    "path": f"{name}/task.yaml",
                    "labels": v.labels,
                    "values": v.values,
                }
            )
        manifest = {
            "family": spec.family,
            "description_file": str(family_path),
            "seed": seed,
            "seed_use": seed_use(seed),
            "tasks": len(variants),
            "classes": sorted({k for v in variants for k in v.labels}),
            "variants": entries,
        }
        (tmp / MANIFEST).write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")
        if out.exists():
            out.rmdir()
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out / MANIFEST


def generate_set(family_path: Path, seed: int, n: int, out: Path) -> Path:
    """Draw and write a set; returns the manifest path. Raises InputError / ValueError."""
    spec, variants = draw_variants(family_path, seed, n)
    return write_set(family_path, spec, seed, variants, out)
