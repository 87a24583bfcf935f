"""Shared fixtures: the reference material beside the clone, when it is there."""
from __future__ import annotations

from pathlib import Path

import pytest

from rsk.kb.ontology.terms import RS

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
REFERENCE = SHARED / "reference"


# Every word of the RS-RGBD command language (../shared/reference/README.md), the older IROS words,
# the Kinova arm and the special and relation words -> the one ontology term it must resolve to.
VOCABULARY = {
    "beverage": RS.Beverage, "blender_cup": RS.BlenderCup, "centric_bowl": RS.CentricBowl,
    "centric_mug": RS.CentricMug, "cereal_box": RS.CerealBox, "cereal_flake": RS.Cereal,
    "cold_milk": RS.ColdMilk, "cold_oil": RS.ColdOil, "cold_water": RS.ColdWater,
    "glass_cup": RS.GlassCup, "glass_mug": RS.GlassMug, "glass_water_kettle": RS.GlassWaterKettle,
    "hard_bottle": RS.HardBottle, "hard_water_kettle": RS.HardWaterKettle, "hot_milk": RS.HotMilk,
    "hot_water": RS.HotWater, "iron_pan": RS.IronPan, "iron_pot": RS.IronPot, "milk_can": RS.MilkCan,
    "oil_bottle": RS.OilBottle, "paper_cup": RS.PaperCup, "pasta": RS.Pasta, "pasta_box": RS.PastaBox,
    "plastic_bottle": RS.PlasticBottle, "rice": RS.Rice, "rice_bag": RS.RiceBag,
    "water": RS.Water, "milk": RS.Milk, "oil": RS.Oil,
    "human": RS.HumanHand, "wam": RS.WAMArm, "kinova": RS.KinovaArm,
    "grasp": RS.Grasping, "release": RS.Releasing, "pour": RS.Pouring, "hold": RS.Holding,
    "move": RS.Moving, "empty_move": RS.EmptyMoving, "point": RS.Pointing, "intend": RS.Intending,
    "none": RS.NoAction, "empty": RS.Empty,
    "from": RS.hasSource, "to": RS.hasDestination, "with": RS.contains,
}


@pytest.fixture
def authors_owl() -> Path:
    """The authors' published ontology; tests that need it skip in a user's own clone."""
    path = REFERENCE / "authors_object_onto.owl"
    if not path.exists():
        pytest.skip(f"{path} not present (../shared/reference is only beside rsk's own checkout)")
    return path
