"""The caption vocabulary: words <-> ids with four distinct special tokens.

    vocab = Vocabulary.build(["wam grasp glass_cup", "human pour water from glass_cup to centric_bowl"])
    ids = vocab.encode("wam grasp glass_cup", max_len=15)   # [4, 7, 5, EOS]

Unlike the authors' pipeline: PAD, BOS, EOS and UNK have four different ids; an unknown word becomes
UNK (it is never deleted, so the reference keeps its length); decoding stops at the first EOS; a too
long caption keeps its first words (it is cut at the end, never at the front).
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Iterable, Sequence

PAD, BOS, EOS, UNK = "<pad>", "<bos>", "<eos>", "<unk>"
SPECIALS = (PAD, BOS, EOS, UNK)
PAD_ID, BOS_ID, EOS_ID, UNK_ID = range(4)


def tokenize(sentence: str) -> list[str]:
    """The command language is lower-case words separated by blanks (`glass_cup` is one word)."""
    return sentence.lower().split()


class Vocabulary:
    """An ordered word list; ids 0..3 are PAD, BOS, EOS, UNK, then the words in sorted order."""

    def __init__(self, words: Iterable[str]):
        words = list(words)
        if tuple(words[:4]) != SPECIALS:
            words = list(SPECIALS) + [w for w in words if w not in SPECIALS]
        if len(set(words)) != len(words):
            raise ValueError("vocabulary words must be unique")
        self.words: list[str] = words
        self.index: dict[str, int] = {w: i for i, w in enumerate(words)}

    @classmethod
    def build(cls, sentences: Iterable[str], min_count: int = 1) -> Vocabulary:
        counts = Counter(w for s in sentences for w in tokenize(s))
        return cls(sorted(w for w, n in counts.items() if n >= min_count and w not in SPECIALS))

    def __len__(self) -> int:
        return len(self.words)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Vocabulary) and self.words == other.words

    def __contains__(self, word: str) -> bool:
        return word in self.index

    def id(self, word: str) -> int:
        return self.index.get(word, UNK_ID)

    def encode(self, sentence: str | Sequence[str], max_len: int = 15) -> list[int]:
        """Word ids followed by EOS; at most `max_len` words (the first ones), so at most max_len + 1 ids."""
        tokens = tokenize(sentence) if isinstance(sentence, str) else list(sentence)
        return [self.id(w) for w in tokens[:max_len]] + [EOS_ID]

    def decode(self, ids: Iterable[int]) -> list[str]:
        """Words up to (not including) the first EOS; PAD and BOS are skipped, UNK is kept as `<unk>`."""
        out = []
        for i in ids:
            i = int(i)
            if i == EOS_ID:
                break
            if i in (PAD_ID, BOS_ID):
                continue
            out.append(self.words[i])
        return out

    def to_list(self) -> list[str]:
        return list(self.words)
