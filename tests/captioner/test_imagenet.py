"""The ImageNet-1k class loader, and (where installed) WordNet 3.0 agreeing with the class list.

The list's own shape (1000 sorted, unique wnids) is checked in test_imagenet_synsets.py.
"""
from __future__ import annotations

import re
from pathlib import Path

import pytest

from rsk.captioner.imagenet import CLASSES, imagenet_classes, imagenet_index

WORDNET_NOUNS = Path("/usr/share/wordnet/data.noun")  # Debian's wordnet-base (WordNet 3.0)


def test_loader_gives_logit_index_order():
    classes = imagenet_classes()
    assert len(classes) == CLASSES and [c.index for c in classes] == list(range(1000))
    assert (classes[0].wnid, classes[0].name) == ("n01440764", "tench")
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
            nouns[fields[0]] = [re.sub(r"\(.*\)$", "", fields[4 + 2 * i]).replace("_", " ").lower()
                                for i in range(count)]
    return nouns


def test_every_class_is_a_wordnet_30_noun_synset_named_by_its_lemma():
    nouns = wordnet_nouns()
    for c in imagenet_classes():
        lemmas = nouns.get(c.wnid[1:])
        assert lemmas is not None, c
        assert c.name.lower() in (lemmas[0], " ".join(lemmas[:2])), (c, lemmas)
