"""The 1000 ImageNet-1k (ILSVRC-2012) classes in class-index order: WordNet 3.0 noun synset ids and names.

    imagenet_classes()[898]   # ImageNetClass(index=898, wnid='n04557648', names=('water bottle',))

An ImageNet-1k classifier's logit i (EfficientNet-Lite0's head, for one) is the class on line i + 1 of
`captioner/data/imagenet_synsets.txt`: `<wnid> <name>, <name>, ...`, sorted by wnid, which is how
ILSVRC-2012 numbers its classes. A wnid is `n` + the 8-digit offset of the noun synset in WordNet 3.0
(`n04557648` is the synset `04557648-n`), so the ontology's WordNet mappings join it by that offset.
The list was taken from timm 1.0.31 (Apache-2.0; `timm/data/_info/imagenet_synsets.txt` and
`imagenet_synset_to_lemma.txt`) and checked against WordNet 3.0 itself (Debian's `wordnet-base`):
every wnid is a noun synset there and its first name is that synset's first lemma.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from importlib.resources import files

SYNSETS_FILE = "imagenet_synsets.txt"
CLASSES = 1000


@dataclass(frozen=True)
class ImageNetClass:
    """One ImageNet-1k class: its logit index, WordNet 3.0 id and names (the synset's lemmas)."""

    index: int
    wnid: str  # "n" + 8-digit WordNet 3.0 noun offset
    names: tuple[str, ...]

    @property
    def name(self) -> str:
        return self.names[0]


@lru_cache(maxsize=1)
def imagenet_classes() -> tuple[ImageNetClass, ...]:
    """The 1000 classes, position i = logit i."""
    text = (files("rsk.captioner") / "data" / SYNSETS_FILE).read_text(encoding="utf-8")
    classes = []
    for index, line in enumerate(text.splitlines()):
        wnid, _, names = line.partition(" ")
        classes.append(ImageNetClass(index, wnid, tuple(n.strip() for n in names.split(","))))
    return tuple(classes)


def imagenet_index() -> dict[str, int]:
    """wnid -> logit index."""
    return {c.wnid: c.index for c in imagenet_classes()}
