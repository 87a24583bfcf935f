"""rsk.kb.evaluation: captions of real clips judged against hand labels through the ontology (no torch).

    from rsk.kb.evaluation.judge import read_labels, score_runs

- `metrics`: balanced accuracy, hierarchical precision/recall/F1, expected calibration error, AUROC
- `judge`: the labels file, the taxonomy, one clip's judgement, a model's scores
- `page`: the score table, the results page (docs/real-video.md), JSON lines, contact-sheet picks
"""
