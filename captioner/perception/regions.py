"""What the frozen ImageNet head of EfficientNet-Lite0 sees where: class probabilities of image regions.

    scorer = load_region_scorer()                      # ONNX, exported once and cached like the backbone
    grid = scorer.logits(frame_rgb)                    # per-cell ImageNet logits (h, w, 1000)
    for region in regions(grid, keep=wanted_classes): region.box, region.mass, region.top

The network's classifier is linear after a spatial mean, so the logits of any window of cells are the
mean of its cells' logits: one pass of the fully convolutional trunk (at a few hundred pixels) scores
every window of 1 to 5 cells at once, each as if the window had been cropped and classified. That is
the "what is it" half of recognising real objects: ImageNet-1k's classes are WordNet noun synsets, and
dozens are kitchen containers (water bottle, coffee mug, teapot, Dutch oven, ...). The classes are
reported as ImageNet indices and WordNet 3.0 synset ids (rsk.captioner.imagenet);
what they mean is the ontology's business (its skos matches), not this module's.
"""
from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from rsk.captioner.backbone import (ONNX_OPSET, cache_dir, cpu_session, efficientnet_net, efficientnet_weights,
                                    feature_module, file_sha256)
from rsk.captioner.imagenet import imagenet_classes
from rsk.errors import CheckpointError

SHORT_SIDE = 576  # the trunk's input: the frame's short side scaled to 576 px (18 cells of 32 px), or its own if smaller
MAX_CELLS = 32    # and its long side to at most 32 cells (1024 px)
WINDOWS = (1, 2, 3, 4, 6, 8)  # square windows, in cells (8 cells: a third of the frame height)


def input_size(height: int, width: int) -> tuple[int, int]:
    """(H, W) multiples of 32 for a frame: short side SHORT_SIDE (or the frame's own, if smaller), aspect kept."""
    short = min(height, width)
    scale = min(SHORT_SIDE, max(64, short)) / short
    cells = lambda side: int(min(MAX_CELLS, max(2, round(side * scale / 32))))  # noqa: E731
    return cells(height) * 32, cells(width) * 32


@dataclass(frozen=True)
class Region:
    """A square window of the frame with what the ImageNet head says it is.

    box: (x0, y0, x1, y1) as fractions of the frame; probs: the full softmax over the 1000 classes;
    mass: the probability summed over the classes asked for (all when none were).
    """

    box: tuple[float, float, float, float]
    cells: int
    probs: np.ndarray
    mass: float

    @property
    def centre(self) -> tuple[float, float]:
        return (self.box[0] + self.box[2]) / 2, (self.box[1] + self.box[3]) / 2

    def top(self, k: int = 5, keep: np.ndarray | None = None) -> list[tuple[str, float]]:
        """The k most probable (wnid, p), among the `keep` indices when given."""
        idx = np.arange(len(self.probs)) if keep is None else keep
        order = idx[np.argsort(-self.probs[idx])[:k]]
        classes = imagenet_classes()
        return [(classes[i].wnid, float(self.probs[i])) for i in order]


def regions(logits: np.ndarray, keep: np.ndarray | None = None, sizes: Sequence[int] = WINDOWS,
            min_mass: float = 0.2, limit: int = 12) -> list[Region]:
    """The best windows of a per-cell logit grid (h, w, 1000), as non-overlapping regions.

    A window's score is its probability mass on `keep` (ImageNet indices; all classes when None).
    Windows are taken greedily by mass (in steps of 0.05, the larger window first among equals: it
    explains the object whole); one that overlaps a taken one by more than half of the smaller is
    dropped, so a region is reported once at the scale that explains it best.
    """
    h, w, k = logits.shape
    ii = np.zeros((h + 1, w + 1, k), np.float64)
    ii[1:, 1:] = logits.cumsum(0).cumsum(1)
    cand = []
    for s in sizes:
        if s > h or s > w:
            continue
        # (h-s+1, w-s+1, k): window means from the float64 sums, the softmax in float32 (a third of the time)
        mean = ((ii[s:, s:] - ii[:-s, s:] - ii[s:, :-s] + ii[:-s, :-s]) / (s * s)).astype(np.float32)
        mean -= mean.max(-1, keepdims=True)
        e = np.exp(mean)
        total = e.sum(-1, dtype=np.float64)
        mass = e[..., keep].sum(-1, dtype=np.float64) / total if keep is not None else np.ones(e.shape[:2])
        for y, x in zip(*np.nonzero(mass >= min_mass)):
            cand.append((float(mass[y, x]), s, int(y), int(x), e[y, x] / np.float32(total[y, x])))
    cand.sort(key=lambda c: (-int(c[0] * 20 + 1e-9), -c[1], -c[0]))
    taken: list[Region] = []
    for mass, s, y, x, p in cand:
        box = (x / w, y / h, (x + s) / w, (y + s) / h)
        if any(_overlap(box, r.box) > 0.5 for r in taken):
            continue
        taken.append(Region(box, s, p.astype(np.float32), mass))
        if len(taken) >= limit:
            break
    return taken


def _overlap(a, b) -> float:
    """Intersection over the smaller box's area."""
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    small = min((a[2] - a[0]) * (a[3] - a[1]), (b[2] - b[0]) * (b[3] - b[1]))
    return ix * iy / small if small > 0 else 0.0


class RegionScorer:
    """EfficientNet-Lite0's trunk and its classifier as a 1x1 convolution, run by onnxruntime on any
    input whose sides are multiples of 32 (its 'same' paddings are then those of 224 px)."""

    def __init__(self, onnx_path: Path, threads: int | None = None):
        self.session = cpu_session(onnx_path, threads)
        self.onnx_path = onnx_path

    def logits(self, image: np.ndarray) -> np.ndarray:
        """(h, w, 1000) ImageNet logits of each 32-px cell of an RGB uint8 frame."""
        import cv2

        H, W = input_size(*image.shape[:2])
        resized = cv2.resize(image, (W, H), interpolation=cv2.INTER_AREA)
        out = self.session.run(None, {"images": resized[None]})[0][0]  # (1000, h, w)
        return np.ascontiguousarray(out.transpose(1, 2, 0))


def _region_module(weights: Path):
    """uint8 (B, H, W, 3) RGB -> (B, 1000, H/32, W/32): the ImageNet classifier applied to every cell of
    the last feature map (the backbones' normalising wrapper, captioner.backbone.feature_module)."""
    import torch

    def cell_logits(inner, x):
        f = inner.extract_features(x)  # (B, 1280, H/32, W/32)
        return torch.einsum("kc,bchw->bkhw", inner._fc.weight, f) + inner._fc.bias.view(1, -1, 1, 1)

    return feature_module(efficientnet_net(weights), cell_logits).eval()


REGION_MODEL = "efficientnet-lite0-cells"  # the ONNX file's name, beside the backbones' (backbone.onnx_file_name)


def load_region_scorer(threads: int | None = None) -> RegionScorer:
    """The region scorer of EfficientNet-Lite0's ImageNet weights, as ONNX: from the cache, else the
    file the package ships (an install without torch runs it), else exported once from PyTorch."""
    from rsk.captioner.backbone import _torch_available, bundled_onnx, onnx_file_name

    try:
        weights = efficientnet_weights()
    except CheckpointError:
        weights = None  # no weights package: only a shipped file can run
    if weights is None:
        path = bundled_onnx(REGION_MODEL)
        if path is None:
            raise CheckpointError("the ImageNet region scorer is neither shipped nor exportable here: "
                                  "pip install 'rsk[train]' once (or caption with --no-perception)")
        return RegionScorer(path, threads=threads)
    sha = file_sha256(weights)
    path = cache_dir() / onnx_file_name(REGION_MODEL, sha)
    if not path.is_file():
        path = bundled_onnx(REGION_MODEL, sha) or path
    if not path.is_file():
        if not _torch_available():
            raise CheckpointError("the ImageNet region scorer has no ONNX file for these weights and torch is not "
                                  "installed to export one: pip install 'rsk[train]' once")
        export_region_scorer(path, weights)
    try:
        return RegionScorer(path, threads=threads)
    except Exception:  # a damaged or foreign cache file: export again, once
        if not _torch_available() or path.parent != cache_dir():
            raise CheckpointError(f"{path}: onnxruntime cannot load it; delete it (it is made again)") from None
        export_region_scorer(path, weights)
        return RegionScorer(path, threads=threads)


def export_region_scorer(path: Path, weights: Path, half_weights: bool = False) -> Path:
    """Export the region scorer to ONNX, atomically. `half_weights` stores the larger weights as
    float16 with a cast back to float32 (half the file; onnxruntime folds the casts when it loads the
    graph, so it computes in float32 as before): how the package ships it."""
    import torch

    module = _region_module(weights)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with warnings.catch_warnings(), torch.inference_mode(False), torch.no_grad():
        warnings.simplefilter("ignore")
        torch.onnx.export(module, (torch.zeros(1, 352, 640, 3, dtype=torch.uint8),), str(tmp),
                          input_names=["images"], output_names=["logits"],
                          dynamic_axes={"images": {0: "batch", 1: "height", 2: "width"},
                                        "logits": {0: "batch", 2: "rows", 3: "cols"}},
                          opset_version=ONNX_OPSET, dynamo=False)
    if half_weights:
        _halve_initializers(tmp)
    tmp.replace(path)
    return path


def _halve_initializers(path: Path, smallest: int = 4096) -> None:
    """Every float32 initializer of at least `smallest` values as float16 plus a Cast node to float32."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    model = onnx.load(str(path))
    graph = model.graph
    casts = []
    for init in list(graph.initializer):
        if init.data_type != TensorProto.FLOAT or int(np.prod(init.dims)) < smallest:
            continue
        half = numpy_helper.from_array(numpy_helper.to_array(init).astype(np.float16), init.name + "_f16")
        graph.initializer.remove(init)
        graph.initializer.append(half)
        casts.append(helper.make_node("Cast", [half.name], [init.name], to=TensorProto.FLOAT))
    for node in reversed(casts):
        graph.node.insert(0, node)
    onnx.save(model, str(path))
