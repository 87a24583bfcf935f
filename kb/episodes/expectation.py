"""What comes next, while captioning: a consumer of the caption recorder that runs the online Tracker.

    run = record_run(clips, emit="jsonl", sink=sys.stdout, expect=True)   # rsk caption does this

After each clip is stored, `Expectations` hands its observation (the caption's words with their
probabilities, on the stream's clock) to `rsk.kb.episodes.episode.Tracker`, which knows only the clips so
far, and writes what it expects next into the graph as the clip's `rs:expectedNext`: an `rs:Expectation`
with `rs:expectedCommand`, `rs:expectedAction`, `rs:expectedAgent`, `rs:expectedObject` and
`rs:confidence`, the same nodes `rsk episodes` writes for every clip. The expectation also goes on the
clip's record (`record.expected`), which the JSON lines carry as `expected_next`, so a robot can act on it
the moment the clip is captioned.
"""
from __future__ import annotations

from typing import Any, Sequence

from rsk.kb.episodes.decoder import observation
from rsk.kb.episodes.episode import Tracker, expectation_lines, expected_json
from rsk.kb.episodes.grammar import TaskGrammar


class Expectations:
    """A recorder consumer: each clip's expected next step, into the graph and onto its record."""

    def __init__(self, graph: Any, grammar: TaskGrammar | None = None, workcell: Sequence[str] | None = None):
        from rsk.kb.ontology.linking import Linker

        self.graph = graph
        self.grammar = grammar or TaskGrammar.load()
        self.tracker = Tracker(self.grammar, workcell=workcell)
        self.linker = Linker.default()
        self.written = 0

    def __call__(self, rec: Any) -> None:
        clip, write = rec.observation, rec.write
        iri = str(write.iri)
        obs = observation(clip.text, write.start, write.end, list(clip.probs), clip.confidence, ref=iri,
                          linker=self.linker, anticipation=clip.anticipation)
        expected = self.tracker.add(obs)
        rec.expected = expected_json(expected)
        if expected is None:
            return
        lines = expectation_lines(iri, f"{iri}/next", expected, self.graph.base, self.grammar)
        self.graph.annotate("".join(line + " .\n" for line in lines))
        self.written += 1
