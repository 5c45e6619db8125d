"""Provenance by content: what every output file records about how it was made.

`input_hash` = hash(stage, model, hashed settings, the input_hash of every input read, extra
content, package version, code fingerprint). The stage graph compares these hashes (never
clocks) to decide whether a file is current, and the same hash keys the joblib cache; the
stand-alone tools (simulate, treadmill) build their metadata here too.
"""

from __future__ import annotations

import functools
import hashlib
import json
from datetime import UTC, datetime
from pathlib import Path

from . import __version__


def stable_hash(obj) -> str:
    """Short SHA-256 of obj's canonical JSON."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@functools.cache
def code_fingerprint() -> str:
    """Hash of the package's source files: a result made by other code (a development edit
    between two runs of one version) is stale."""
    root = Path(__file__).resolve().parent
    h = hashlib.sha256()
    for f in sorted(root.rglob("*.py")):
        h.update(f.relative_to(root).as_posix().encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


def model_record(model) -> dict:
    """What identifies a model: its tyre's name and its parameters."""
    return {"tyre": getattr(model, "tyre", "brush"), **model.as_dict()}


def metadata(
    stage: str,
    config,
    settings: dict,
    hashed: dict | None = None,
    inputs: dict | None = None,
    overrides: dict | None = None,
    content=None,
) -> dict:
    """The metadata an output records. settings: everything to record; hashed: the part of it
    that decides the result (default: all of it); inputs: {input: its input_hash}."""
    hashed = settings if hashed is None else hashed
    inputs = inputs or {}
    model = model_record(config.model)
    input_hash = stable_hash([stage, model, hashed, inputs, content, __version__, code_fingerprint()])
    return {
        "stage": stage,
        "config_name": config.name,
        "config_hash": config.hash,
        "model": model,
        "settings": settings,
        "hashed_settings": hashed,
        "overrides": overrides or {},
        "inputs": inputs,
        "content": content,
        "input_hash": input_hash,
        "shimmy_version": __version__,
        "shimmy_code": code_fingerprint(),
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
    }


def why_stale(stage: str, old: dict, new: dict) -> str:
    """A short reason why the recorded metadata `old` does not match `new`."""
    if old.get("shimmy_version") != new["shimmy_version"]:
        return f"made by shimmy {old.get('shimmy_version')}"
    if old.get("shimmy_code") != new["shimmy_code"]:
        return "made by other shimmy code (the source files changed)"
    if old.get("model") != new["model"]:
        keys = [k for k in new["model"] if (old.get("model") or {}).get(k) != new["model"][k]]
        return "the [model] table changed" + (f" ({', '.join(keys)})" if keys else "")
    hashed_old, hashed_new = old.get("hashed_settings", {}), new["hashed_settings"]
    changed = [k for k in hashed_new if hashed_old.get(k) != hashed_new[k]]
    if changed:
        k = changed[0]
        return f"{stage} setting {k} changed ({hashed_old.get(k)!r} -> {hashed_new[k]!r})"
    for up, h in new["inputs"].items():
        if old.get("inputs", {}).get(up) != h:
            return f"its input {up} changed"
    if old.get("content") != new.get("content"):
        return "an input file changed"
    return "its provenance differs"
