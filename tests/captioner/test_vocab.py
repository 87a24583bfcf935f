"""The vocabulary: four distinct special tokens, unknown words kept as UNK, EOS cuts, long captions cut at the end."""
from __future__ import annotations

from rsk.captioner.vocab import BOS_ID, EOS_ID, PAD_ID, SPECIALS, UNK, UNK_ID, Vocabulary

SENTENCES = ["wam grasp glass_cup", "human pour cold_water from glass_cup to centric_bowl", "wam release glass_cup"]


def test_special_tokens_are_distinct():
    vocab = Vocabulary.build(SENTENCES)
    assert len({PAD_ID, BOS_ID, EOS_ID, UNK_ID}) == 4
    assert vocab.words[:4] == list(SPECIALS)
    assert all(vocab.id(w) >= 4 for s in SENTENCES for w in s.split())


def test_round_trip():
    vocab = Vocabulary.build(SENTENCES)
    for s in SENTENCES:
        ids = vocab.encode(s)
        assert ids[-1] == EOS_ID
        assert " ".join(vocab.decode(ids)) == s
    assert Vocabulary(vocab.to_list()) == vocab


def test_unknown_word_becomes_unk_not_deleted():
    vocab = Vocabulary.build(SENTENCES)
    ids = vocab.encode("wam grasp paper_cup")
    assert len(ids) == 4 and ids[2] == UNK_ID
    assert vocab.decode(ids) == ["wam", "grasp", UNK]


def test_decoding_stops_at_first_eos():
    vocab = Vocabulary.build(SENTENCES)
    ids = [vocab.id("wam"), vocab.id("grasp"), EOS_ID, vocab.id("glass_cup"), EOS_ID]
    assert vocab.decode(ids) == ["wam", "grasp"]
    assert vocab.decode([BOS_ID, vocab.id("wam"), PAD_ID, EOS_ID]) == ["wam"]


def test_long_caption_keeps_its_first_words():
    vocab = Vocabulary.build(SENTENCES)
    ids = vocab.encode(SENTENCES[1], max_len=3)
    assert vocab.decode(ids) == ["human", "pour", "cold_water"]
    assert ids[-1] == EOS_ID and len(ids) == 4
