"""The ImageNet-1k class list: its shape, its loader, and (where installed) WordNet 3.0 agreeing with it."""
from __future__ import annotations

import re
from importlib.resources import files
from pathlib import Path

import pytest

from rsk.captioner.imagenet import CLASSES, imagenet_classes, imagenet_index

WORDNET_NOUNS = Path("/usr/share/wordnet/data.noun")  # Debian's wordnet-base (WordNet 3.0)


def lines() -> list[str]:
    return (files("rsk.captioner") / "data" / "imagenet_synsets.txt").read_text(encoding="utf-8").splitlines()


def test_file_shape_1000_sorted_unique_wnids_with_names():
    rows = lines()
    assert len(rows) == CLASSES == 1000
    wnids = [row.split(" ", 1)[0] for row in rows]
    assert all(re.fullmatch(r"n\d{8} \S.*\S", row) for row in rows)
    assert wnids == sorted(wnids) and len(set(wnids)) == 1000
    assert wnids[0] == "n01440764" and wnids[-1] == "n15075141"  # tench ... toilet tissue


def test_loader_gives_logit_index_order():
    classes = imagenet_classes()
    assert [c.index for c in classes] == list(range(1000))
    assert (classes[0].wnid, classes[0].names) == ("n01440764", ("tench", "Tinca tinca"))
    assert (classes[898].wnid, classes[898].name) == ("n04557648", "water bottle")
    assert (classes[504].wnid, classes[504].name) == ("n03063599", "coffee mug")
    assert (classes[849].wnid, classes[849].name) == ("n04398044", "teapot")
    assert imagenet_index()["n04557648"] == 898


def wordnet_nouns() -> dict[str, list[str]]:
    """offset -> lemmas, from WordNet 3.0's data.noun."""
    if not WORDNET_NOUNS.exists():
        pytest.skip(f"{WORDNET_NOUNS} not present (apt-get install wordnet-base for WordNet 3.0)")
    nouns = {}
    with WORDNET_NOUNS.open(encoding="latin-1") as handle:
        for line in handle:
            if line.startswith("  "):  # the licence header
                continue
            fields = line.split()
            count = int(fields[3], 16)
            nouns[fields[0]] = [fields[4 + 2 * i].replace("_", " ") for i in range(count)]
    return nouns


def test_every_wnid_is_a_wordnet_30_noun_synset_with_that_first_name():
    nouns = wordnet_nouns()
    for c in imagenet_classes():
        lemmas = nouns.get(c.wnid[1:])
        assert lemmas is not None, c
        assert re.sub(r"\(.*\)$", "", lemmas[0]).lower() == c.name.lower(), (c, lemmas)
