"""``fingergait demo-data``: a synthetic study in the raw data contract, with its ground truth.

The grasp and rotate parts live in ``demo_grasp`` and ``demo_rotate``; this
module writes the study's shared files and ``truth.json``.  The same seed
gives byte-identical files.
"""
from __future__ import annotations

from pathlib import Path

from . import demo_grasp, demo_rotate
from .atomic import write_json, write_text


def write_demo_study(root: str | Path, seed: int = 0, encoding: str = "json") -> dict:
    """The demo study; ``encoding`` is the sample blocks' (json or protobuf; the values are float32 in protobuf)."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    truth = {"seed": seed, "grasp": demo_grasp.write(root, seed, encoding=encoding),
             "rotate": demo_rotate.write(root, seed, encoding)}
    subjects = sorted(set(truth["grasp"]["subjects"]) | set(truth["rotate"]["subjects"]))
    write_json(root / "dataset_description.json", {
        "Name": "fingergait demo study (synthetic)",
        "License": "CC0-1.0",
        "Authors": ["fingergait demo-data generator"],
        "GeneratedBy": [{"Name": "fingergait demo-data", "Seed": seed}],
    })
    write_text(root / "participants.tsv",
               "participant_id\tgroup\n" + "".join(f"sub-{s}\tdemo\n" for s in subjects))
    write_json(root / "truth.json", truth)
    return truth
