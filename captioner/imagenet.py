"""The 1000 ImageNet-1k (ILSVRC-2012) classes in class-index order: WordNet 3.0 noun synset ids and names.

    imagenet_classes()[898]   # ImageNetClass(index=898, wnid='n04557648', name='water bottle')

An ImageNet-1k classifier's logit i (EfficientNet-Lite0's head, for one) is the class on line i + 1 of
`captioner/data/imagenet_synsets.txt`: `<wnid> <name>`, sorted by wnid, which is how ILSVRC-2012
numbers its classes. A wnid is `n` + the 8-digit offset of the noun synset in WordNet 3.0
(`n04557648` is the synset `04557648-n`), so the ontology's WordNet mappings join it by that offset.
The name is the synset's first lemma (`n03710721`, the second of two `maillot` classes, is named by
both of its lemmas). The same 1000 ids in the same order are in timm 1.0.31
(`timm/data/_info/imagenet_synsets.txt`), and tests/captioner/test_imagenet.py checks every id and
name against WordNet 3.0 itself where it is installed (Debian's `wordnet-base`).
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib.resources import files

SYNSETS_FILE = "imagenet_synsets.txt"
CLASSES = 1000


@dataclass(frozen=True)
class ImageNetClass:
    """One ImageNet-1k class: its logit index, WordNet 3.0 id and name."""

    index: int
    wnid: str  # "n" + 8-digit WordNet 3.0 noun offset
    name: str


@lru_cache(maxsize=1)
def imagenet_classes() -> tuple[ImageNetClass, ...]:
    """The 1000 classes, position i = logit i."""
    text = (files("rsk.captioner") / "data" / SYNSETS_FILE).read_text(encoding="utf-8")
    classes = []
    for index, line in enumerate(text.splitlines()):
        wnid, _, name = line.partition(" ")
        classes.append(ImageNetClass(index, wnid, name.strip()))
    return tuple(classes)


def imagenet_index() -> dict[str, int]:
    """wnid -> logit index."""
    return {c.wnid: c.index for c in imagenet_classes()}
