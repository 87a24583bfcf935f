"""The ImageNet-1k synset list the ImageNet head's 1000 outputs are read through."""
from importlib.resources import files


def test_imagenet_synsets_are_the_sorted_ilsvrc_1000():
    lines = (files("rsk.captioner") / "data" / "imagenet_synsets.txt").read_text().splitlines()
    wnids = [line.split(" ", 1)[0] for line in lines]
    assert len(wnids) == 1000 and len(set(wnids)) == 1000
    assert wnids == sorted(wnids)  # the class index is the rank of the wnid
    assert all(w.startswith("n") and len(w) == 9 and w[1:].isdigit() for w in wnids)
    names = dict(line.split(" ", 1) for line in lines)
    # indices every ImageNet model agrees on
    assert lines[504].endswith("coffee mug") and lines[898].endswith("water bottle")
    assert lines[849].endswith("teapot") and names["n07930864"] == "cup"
