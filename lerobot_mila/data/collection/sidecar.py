"""The sidecar ``meta/mila_collection.json`` and the checkpoint it points to.

The sidecar keeps the collection parameters, the seed of every episode, every attempt and the
last checkpoint; it is rewritten atomically after every written attempt. This module reads and
writes it, rolls a dataset whose writer was killed back to its last checkpoint, and turns it into
the text of the dataset card (:func:`card_kwargs`).
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
from pathlib import Path

from lerobot_mila.data.collection.spec import KIND_DEFAULTS, CollectionError

SIDECAR = Path("meta") / "mila_collection.json"
CHECKPOINT_DIR = Path("meta") / "mila_checkpoint"  # copies of CHECKPOINTED_META at the last checkpoint
CHECKPOINTED_META = ("info.json", "stats.json", "tasks.parquet")  # what LeRobot rewrites in place
SIDECAR_FORMAT = 1

SUBTASK_NOTE = (
    "`subtask_index` is the privileged stage of the task at each frame, read from the simulator "
    "(0 reach and grasp, 1 place in the basket, 2 push the basket onto the marker). It exists for the "
    "baselines that need segmented demonstrations (MAML, GCBC). **MiLa must never read it**: MiLa learns "
    "from unsegmented demonstrations (video and robot trajectory only)."
)


def _write_json_atomic(path: Path, payload: dict) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(payload, indent=1))
    with open(tmp, "rb") as handle:
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def read_sidecar(root: str | Path) -> dict | None:
    path = Path(root) / SIDECAR
    return json.loads(path.read_text()) if path.is_file() else None


def _dataset_files(root: Path) -> list[str]:
    """The files LeRobot appends to (each new writer session opens new ones)."""
    out = []
    for top in ("data", "videos", Path("meta") / "episodes"):
        base = root / top
        if base.is_dir():
            out += [p.relative_to(root).as_posix() for p in base.rglob("*") if p.is_file()]
    return sorted(out)


def _tree_size(root: Path) -> int:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) if root.is_dir() else 0


def _rollback(root: Path, sidecar: dict) -> str:
    """Bring a dataset whose writer was killed back to its last checkpoint; return what was done."""
    checkpoint = sidecar.get("checkpoint")
    if checkpoint is None:
        # Killed while the very first attempt was written: nothing durable; remove what we wrote.
        shutil.rmtree(root)
        return "the collection was killed before its first checkpoint: starting it again"
    backup = root / str(checkpoint.get("backup"))
    if checkpoint.get("backup") is None or not all((backup / n).is_file() for n in ("info.json", "stats.json")):
        raise CollectionError(
            f"{root} was left half-written and its checkpoint copy ({backup}) is missing, so it cannot be rolled "
            "back: collect into a new --root."
        )
    keep = set(checkpoint["files"])
    for path in _dataset_files(root):
        if path not in keep:
            (root / path).unlink()
    for top in ("data", "videos", "meta/episodes", "images"):
        base = root / top
        if base.is_dir():
            for d in sorted((p for p in base.rglob("*") if p.is_dir()), key=lambda p: -len(p.parts)):
                with contextlib.suppress(OSError):
                    d.rmdir()
    shutil.rmtree(root / "images", ignore_errors=True)
    for tmp in root.glob("tmp*"):  # LeRobot's streaming encoder writes into mkdtemp(dir=root)
        if tmp.is_dir():
            shutil.rmtree(tmp, ignore_errors=True)
    for name in CHECKPOINTED_META:
        if (backup / name).is_file():
            shutil.copy2(backup / name, root / "meta" / name)
    lost = len(sidecar["episodes"]) - checkpoint["episodes"]
    sidecar["attempts"] = sidecar["attempts"][: checkpoint["attempts"]]
    sidecar["episodes"] = sidecar["episodes"][: checkpoint["episodes"]]
    sidecar["state"] = "finalized"
    _write_json_atomic(root / SIDECAR, sidecar)
    return (
        f"the previous run was killed without finalizing: rolled back to its last checkpoint "
        f"({checkpoint['episodes']} episodes; {max(lost, 0)} later episode(s) will be collected again)"
    )


def card_kwargs(sidecar: dict) -> dict:
    """Text for LeRobot's dataset card (``create_lerobot_dataset_card`` / ``push_to_hub(**kwargs)``)."""
    p = sidecar.get("parameters", {})
    kind = p.get("kind", "?")
    what = KIND_DEFAULTS[kind].what if kind in KIND_DEFAULTS else ""
    description = "\n\n".join(
        [
            f"Scripted demonstrations of the lerobot_mila MuJoCo Franka Panda benchmark: reach and grasp an "
            f"object, place it in the basket, push the basket onto the red marker. Kind: **{kind}** ({what}); "
            f"variant {p.get('variant')}, objects {p.get('object_set')} ({len(p.get('objects', []))}), "
            f"{p.get('episodes')} episode(s) per {'skill' if kind == 'skills' else 'object'}, "
            f"images {p.get('image_height')}x{p.get('image_width')}, base seed {p.get('seed')}.",
            "Features: `observation.images.top` (top camera, video), `observation.state` (joint1..7 in rad, "
            "gripper closure in [0, 1], end-effector x, y, z in m), `action` (absolute end-effector target "
            "x, y, z in m and gripper command in [0, 1]), the task string (one task per object; "
            "\"skill: reach\" etc. in a skills set) and `subtask_index`.",
            SUBTASK_NOTE,
            f"Collection parameters, the seed of every episode and every dropped attempt: `{SIDECAR.as_posix()}`.",
        ]
    )
    return {"dataset_description": description}
