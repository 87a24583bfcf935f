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
# The 26 object words of RS-RGBD keep their meaning whatever is added below them.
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
# Open-world words (issue 16): the arms of the real-clip labels (franka, xarm7, ur_arm, robot_arm), the
# generic words that name the superclasses, and the ImageNet kitchen objects.
VOCABULARY.update({
    "robot": RS.RobotArm, "robot_arm": RS.RobotArm, "franka": RS.FrankaArm, "panda": RS.FrankaArm,
    "fr3": RS.FrankaArm, "xarm": RS.XArm, "xarm7": RS.XArm, "ur_arm": RS.URArm, "ur5": RS.URArm,
    "ur10e": RS.URArm, "jaco": RS.KinovaArm, "gen3": RS.KinovaArm, "barrett_wam": RS.WAMArm,
    "hand": RS.HumanHand, "person": RS.HumanHand, "end_effector": RS.EndEffector,
    "parallel_gripper": RS.ParallelGripper, "dexterous_hand": RS.DexterousHand,
    "hand_held_gripper": RS.HandHeldGripper,
    "container": RS.Container, "bottle": RS.Bottle, "cup": RS.Cup, "mug": RS.Mug, "bowl": RS.Bowl,
    "kettle": RS.WaterKettle, "pot": RS.Pot, "pan": RS.Pan, "box": RS.Box, "bag": RS.Bag, "can": RS.Can,
    "pouring_vessel": RS.PouringVessel, "teapot": RS.Teapot, "coffeepot": RS.Coffeepot,
    "pitcher": RS.Pitcher, "watering_can": RS.WateringCan, "plate": RS.Plate, "bucket": RS.Bucket,
    "packet": RS.Packet, "water_bottle": RS.WaterBottle, "pop_bottle": RS.PopBottle,
    "wine_bottle": RS.WineBottle, "beer_bottle": RS.BeerBottle, "pill_bottle": RS.PillBottle,
    "jug": RS.Jug, "water_jug": RS.WaterJug, "whiskey_jug": RS.WhiskeyJug,
    "measuring_cup": RS.MeasuringCup, "beer_glass": RS.BeerGlass, "goblet": RS.Goblet,
    "coffee_mug": RS.CoffeeMug, "mixing_bowl": RS.MixingBowl, "soup_bowl": RS.SoupBowl,
    "caldron": RS.Caldron, "cauldron": RS.Caldron, "dutch_oven": RS.DutchOven, "saucepan": RS.Saucepan,
    "frying_pan": RS.FryingPan, "skillet": RS.FryingPan, "wok": RS.Wok, "carton": RS.Carton,
    "plastic_bag": RS.PlasticBag, "milk_churn": RS.MilkChurn, "kitchen_utensil": RS.KitchenUtensil,
    "spoon": RS.Spoon, "wooden_spoon": RS.WoodenSpoon, "ladle": RS.Ladle, "spatula": RS.Spatula,
    "lid": RS.Lid,
})


@pytest.fixture
def authors_owl() -> Path:
    """The authors' published ontology; tests that need it skip in a user's own clone."""
    path = REFERENCE / "authors_object_onto.owl"
    if not path.exists():
        pytest.skip(f"{path} not present (../shared/reference is only beside rsk's own checkout)")
    return path
