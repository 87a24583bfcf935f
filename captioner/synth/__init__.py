"""rsk.captioner.synth: table-top manipulation videos with per-frame commands and ground-truth boxes.

    from rsk.captioner.synth import plan_video, render_video, write_dataset
"""
from .render import Renderer, render_video
from .tasks import SPLITS, VideoPlan, plan_video, video_seed
from .writer import SynthReport, write_dataset, write_video

__all__ = ["Renderer", "render_video", "SPLITS", "VideoPlan", "plan_video", "video_seed", "SynthReport",
           "write_dataset", "write_video"]
