"""Reading evaluate.py's attempts.jsonl files for the diagnostic scripts (verify_thresholds.py,
grasp_outcomes.py): each attempt once, however many files or resumed runs hold it; and the seed
lists the scripts that run attempts themselves take (tension_pull.py, grasp_miss.py)."""
from __future__ import annotations

from pathlib import Path

from clothsim.dataset import read_jsonl


def seeds(text: str) -> list[int]:
    """'300000-300007' or '1,5,7' (or both, comma-separated) -> the seeds."""
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b or a) + 1))
    return out


def missing(paths) -> str | None:
    """An error line for the first path that is not a file, or None."""
    for p in paths:
        if not Path(p).is_file():
            return f"error: {p}: no such attempts file"
    return None


def records(paths, cloths=None, fingerprint=None):
    """The attempts in paths (a cut last line is dropped), each (cloth, method, seed,
    fingerprint) once; only those of `cloths`, and of one run's `fingerprint` (an out dir keeps
    the records of earlier code versions too), when given."""
    seen = set()
    for p in paths:
        for r in read_jsonl(p):
            if cloths and r.get("cloth") not in cloths:
                continue
            if fingerprint and r.get("fingerprint") != fingerprint:
                continue
            key = (r.get("cloth"), r["method"], r["seed"], r.get("fingerprint"))
            if key not in seen:
                seen.add(key)
                yield r
