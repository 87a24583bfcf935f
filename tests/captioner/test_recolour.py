"""Recoloured training copies (train extra.recolour_share): the look, and what training does with it."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rsk.captioner.features import FeatureStore, LOOK, apply_look, parent_key, video_look
from rsk.captioner.model import load_checkpoint
from rsk.captioner.train import train_dataset
from rsk.errors import UsageError


def test_a_look_turns_hues_and_scales_saturation_and_brightness():
    image = np.zeros((1, 2, 3, 3), np.uint8)
    image[0, 0, :] = (255, 0, 0)  # red
    image[0, 1, :] = (0, 0, 255)  # blue
    turned = apply_look(image, {"hue": 60.0, "saturation": 1.0, "value": 1.0})  # OpenCV hue 60 = 120 degrees
    assert tuple(turned[0, 0, 0]) == (0, 255, 0) and tuple(turned[0, 1, 0]) == (255, 0, 0)
    darker = apply_look(image, {"hue": 0.0, "saturation": 1.0, "value": 0.5})
    assert abs(int(darker[0, 0, 0, 0]) - 128) <= 1 and darker[0, 0, 0, 1] == 0
    grey = apply_look(image, {"hue": 0.0, "saturation": 0.0, "value": 1.0})
    assert len(set(grey[0, 0, 0].tolist())) == 1  # no saturation: grey
    assert video_look("t/v", 1, 0) == video_look("t/v", 1, 0)  # reproducible
    assert video_look("t/v", 1, 0) != video_look("t/v", 2, 0) != video_look("t/u", 1, 0)
    assert parent_key(f"t/v{LOOK}1") == "t/v" and parent_key("t/v") == "t/v"


@pytest.fixture(scope="module")
def three_videos(tmp_path_factory):
    from rsk.captioner.synth import write_dataset

    root = tmp_path_factory.mktemp("recolour") / "synth"
    write_dataset(root, videos=3, split="train", width=64, height=48)
    return root


def _preset(tmp_path, root, share: float):
    from rsk.captioner.features import load_labelled

    keys = sorted(v.key for v in load_labelled(root))
    preset = tmp_path / f"p{share}.toml"
    preset.write_text(f"""[model]
hidden = 16
embed = 8
attn_dim = 8
feature_proj = 8
[train]
epochs = 1
frame_stride = 15
clip_step = 15
extra = {{ recolour_share = {share}, val_videos = ["{keys[0]}"] }}
""")
    return preset, keys


def test_training_copies_train_and_validation_stays_original(three_videos, tmp_path):
    preset, keys = _preset(tmp_path, three_videos, 1.0)
    features = tmp_path / "features"
    result = train_dataset(three_videos, tmp_path / "m", preset=preset, features_dir=features)
    (res,) = result.values()
    index = json.loads((features / "index.json").read_text())["videos"]
    assert sorted(index) == sorted([*keys, f"{keys[1]}{LOOK}1", f"{keys[2]}{LOOK}1"])  # no copy of the validation video
    store = FeatureStore(features)
    original, copy = np.asarray(store.video(keys[1]), np.float32), np.asarray(store.video(f"{keys[1]}{LOOK}1"), np.float32)
    assert original.shape == copy.shape and np.abs(original - copy).mean() > 0.01  # a new look, new features
    info = load_checkpoint(res.best).info
    assert info["train_videos"] == keys[1:] and info["val_videos"] == keys[:1]
    plain = train_dataset(three_videos, tmp_path / "plain", preset=_preset(tmp_path, three_videos, 0.0)[0],
                          features_dir=features)
    (base,) = plain.values()
    assert res.train_clips == 2 * base.train_clips and res.val_clips == base.val_clips
    with pytest.raises(UsageError, match="recolour_share"):
        train_dataset(three_videos, tmp_path / "bad", preset=_preset(tmp_path, three_videos, 1.5)[0], features_dir=features)
