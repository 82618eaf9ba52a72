"""The shipped dataset manifests and weight cards verify against each other and the code."""
import hashlib
import json
from pathlib import Path

import pytest

from stack.data import generate
from stack.data.format import FORMAT, FORMAT_VERSION, orientation_checksum
from stack.detection.hypotheses import orientation_set
from stack.geometry.hand import HandGeometry, default_hand

REPO = Path(__file__).resolve().parents[2]
MANIFESTS = sorted((REPO / "data_manifests").glob("*.json"))
CARDS = sorted(REPO.glob("models/*/*.pt.json"))


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize("path", MANIFESTS, ids=lambda p: p.name)
def test_a_manifest_is_complete_and_its_totals_are_its_chunks(path):
    m = json.loads(path.read_text())
    assert (m["format"], m["format_version"]) == (FORMAT, FORMAT_VERSION)
    assert m["complete"] and m["chunks_done"] == m["chunks_expected"] == len(m["chunks"])
    assert generate._totals(m["chunks"]) == m["totals"], "totals are not the sum of the chunks"
    assert all(len(c["sha256"]) == 64 and c["bytes"] > 0 for c in m["chunks"].values())


@pytest.mark.parametrize("card", CARDS, ids=lambda p: str(p.relative_to(REPO)))
def test_a_weight_card_names_a_shipped_manifest_and_fits_the_code(card):
    meta = json.loads(card.read_text())
    shas = {_sha(p): p for p in MANIFESTS}
    data = meta["data"]
    assert data["manifest_sha256"] in shas, f"{card.name}: its dataset manifest is not in data_manifests/"
    manifest = json.loads(shas[data["manifest_sha256"]].read_text())
    assert data["totals"] == manifest["totals"]
    # The fingers and palm: what the networks see. The shipped data were labelled before the
    # hand's body joined the labels (models/qd/README.md), so a card may list no body.
    card_hand = HandGeometry.from_dict(meta["hand"])
    assert card_hand.name == default_hand().name
    assert card_hand.differences(default_hand(), body=False) == [], "made for another hand than the shipped"
    assert card_hand.body in ((), default_hand().body), "made for another body than the shipped hand's"
    if meta["kind"] == "rot":
        assert meta["orientation_set_sha256"] in (None, orientation_checksum(orientation_set()))
