"""How the CLI opens a caption run: the captioner's stream, named by the ontology where it sees the
real world (rsk.kb.ontology.grounding), so every command that captions gives what `rsk caption` gives.

    clips = caption_clips("video.mp4")        # an rsk.clip.ClipStream
    run = record_run(lambda: clips, out=Path("run.ttl"))   # rsk.kb.graph.recorder, re-exported here
"""
from __future__ import annotations

from typing import Any

from rsk.kb.graph.recorder import record_run  # noqa: F401  what a command records a caption run with


def caption_clips(source: str, checkpoint=None, *, perception: bool = True, transitions=None, **options: Any):
    """`caption_source` (rsk.captioner.pipeline) looking for the bundled ontology's objects in clips
    the model does not find familiar, every clip then named through the ontology (GroundedStream);
    `perception=False` keeps the model's own words everywhere. `transitions`: a transition table file
    (`rsk caption --transitions`) for perception's action filter, instead of the bundled table."""
    from rsk.captioner.pipeline import caption_source
    from rsk.kb.episodes.grammar import TaskGrammar
    from rsk.kb.ontology.grounding import GroundedStream, object_synsets

    grammar = TaskGrammar.from_file(transitions) if transitions is not None else None  # before the source opens
    # the synsets are read when a first clip looks unfamiliar (the watcher is made then), not before
    return GroundedStream(caption_source(source, checkpoint, perception=object_synsets if perception else None,
                                         **options), grammar)
