"""Perception of real camera frames with pretrained networks: ImageNet-head regions, hands, motion.

    from rsk.captioner.perception.regions import load_region_scorer, regions
"""
