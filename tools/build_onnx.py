"""Write the ONNX files the package ships, so that `pip install rsk` without torch captions video.

    .venv/bin/python tools/build_onnx.py          # needs torch and the EfficientNet-Lite0 weights package

Writes into captioner/checkpoints/:
- the ONNX form of the shipped checkpoint (`rsk-seq2seq-concat-att.onnx.zip`, see rsk.captioner.runtime);
- the ONNX file of each backbone in BUNDLED_BACKBONES (named by the weights' hash, as the cache
  names it), EfficientNet-Lite0 ImageNet weights under the Apache License 2.0 (captioner/checkpoints/NOTICE);
- the ImageNet region scorer of real-video perception (rsk.captioner.perception.regions: the whole
  network and its classifier as a 1x1 convolution), its weights stored as float16 (9 MB instead of 19;
  onnxruntime computes in float32 as before).
Files of other weights or of backbones no longer listed are removed. Run it after replacing the
shipped checkpoint or changing a backbone's export; tests/captioner/test_runtime.py checks that the
shipped files are those this script writes now.
"""
from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHECKPOINTS = ROOT / "captioner" / "checkpoints"
# the shipped checkpoint's backbone; others are exported on first use where torch is installed
BUNDLED_BACKBONES = ("efficientnet-lite0-s16",)


def main() -> None:
    from rsk.captioner import backbone as bb
    from rsk.captioner.export import export_captioner
    from rsk.captioner.model import load_checkpoint
    from rsk.captioner.runtime import SHIPPED, export_path

    shipped = CHECKPOINTS / SHIPPED
    out = export_captioner(load_checkpoint(shipped), export_path(shipped))
    print(f"wrote {out.relative_to(ROOT)} ({out.stat().st_size:,} bytes)")
    weights = bb.efficientnet_weights()
    sha = bb.file_sha256(weights)
    keep = set()
    for name in BUNDLED_BACKBONES:
        module, _ = bb._efficientnet_module(weights, name=name)
        path = bb.export_onnx(module, CHECKPOINTS / bb.onnx_file_name(name, sha))
        keep.add(path.name)
        print(f"wrote {path.relative_to(ROOT)} ({path.stat().st_size:,} bytes)")
    from rsk.captioner.perception.regions import REGION_MODEL, export_region_scorer

    path = export_region_scorer(CHECKPOINTS / bb.onnx_file_name(REGION_MODEL, sha), weights, half_weights=True)
    keep.add(path.name)
    print(f"wrote {path.relative_to(ROOT)} ({path.stat().st_size:,} bytes)")
    for stale in CHECKPOINTS.glob("*-u8nhwc-opset*.onnx"):
        if stale.name not in keep:
            stale.unlink()
            print(f"removed {stale.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
