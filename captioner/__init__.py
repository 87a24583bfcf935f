"""rsk.captioner: the vision-language plug-in (stream sampling, backbone, seq2seq model); never imports rsk.kb.

    from rsk.captioner.stream import clips
"""
