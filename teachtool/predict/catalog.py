"""The models a front end can pick: every ``*.pt`` in the models folder, labelled from its card
(read without torch)."""

from __future__ import annotations

import math
from pathlib import Path

def models_folder(settings) -> Path:
    from teachtool.config import models_dir

    return Path(getattr(settings, "models_dir", None) or models_dir())


def list_models(folder: Path) -> list[tuple[str, str]]:
    """(path, label) for every ``*.pt`` in ``folder``, with the held-out accuracy from its card
    when there is one (cards are read without torch)."""
    out = []
    if not folder.is_dir():
        return out
    for p in sorted(folder.glob("*.pt")):
        lab = p.stem
        try:
            from teachtool.predict.card import read_card

            card = read_card(p) or {}
            tr = card.get("training", {})
            acc = (card.get("held_out") or {}).get("accuracy") or []
            bits = []
            if tr.get("n_train"):
                bits.append(f"{tr['n_train']} trials")
            if acc and isinstance(acc[-1], float) and math.isfinite(acc[-1]):
                bits.append(f"held-out acc {100 * acc[-1]:.0f} %")
            if bits:
                lab += "  (" + ", ".join(bits) + ")"
        except Exception:  # noqa: BLE001 - a bad card must not hide the model
            lab += "  (no readable card)"
        out.append((str(p), lab))
    return out
