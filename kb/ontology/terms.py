"""rdflib DefinedNamespace of every term of the robot_semantics ontology (rs:), generated from the OWL file.

    from rsk.kb.ontology.terms import RS; RS.ColdWater   # an unknown name raises AttributeError

Regenerate with `.venv/bin/python tools/build_ontology.py`; tests/kb/ontology/test_ontology_content.py checks
that this list and ontology/robot_semantics.owl name the same terms.
"""
from __future__ import annotations

from rdflib.namespace import DefinedNamespace, Namespace
from rdflib.term import URIRef


class RS(DefinedNamespace):
    """https://w3id.org/rsk/onto# : classes, properties and individuals of the Robot Semantics ontology."""

    _NS = Namespace("https://w3id.org/rsk/onto#")
    _fail = True

    Action: URIRef
    Bag: URIRef
    Beverage: URIRef
    BlenderCup: URIRef
    Bottle: URIRef
    Bowl: URIRef
    Box: URIRef
    BurningHot: URIRef
    BurningHotWater: URIRef
    Can: URIRef
    Centric: URIRef
    CentricBowl: URIRef
    CentricMug: URIRef
    Cereal: URIRef
    CerealBox: URIRef
    Clip: URIRef
    Cold: URIRef
    ColdMilk: URIRef
    ColdOil: URIRef
    ColdWater: URIRef
    Container: URIRef
    Context: URIRef
    Cup: URIRef
    Empty: URIRef
    EmptyMoving: URIRef
    Event: URIRef
    FluidFood: URIRef
    Food: URIRef
    Glass: URIRef
    GlassCup: URIRef
    GlassMug: URIRef
    GlassWaterKettle: URIRef
    GranularFood: URIRef
    Grasping: URIRef
    Hard: URIRef
    HardBottle: URIRef
    HardWaterKettle: URIRef
    Holding: URIRef
    Hot: URIRef
    HotMilk: URIRef
    HotOil: URIRef
    HotSubstance: URIRef
    HotWater: URIRef
    HumanGraspable: URIRef
    HumanHand: URIRef
    Intending: URIRef
    Iron: URIRef
    IronPan: URIRef
    IronPot: URIRef
    KinovaArm: URIRef
    KinovaGraspable: URIRef
    Manipulator: URIRef
    MaterialPartition: URIRef
    Milk: URIRef
    MilkCan: URIRef
    Model: URIRef
    Moving: URIRef
    Mug: URIRef
    NoAction: URIRef
    Oil: URIRef
    OilBottle: URIRef
    Pan: URIRef
    Paper: URIRef
    PaperCup: URIRef
    Pasta: URIRef
    PastaBox: URIRef
    PhysicalObject: URIRef
    PhysicalThing: URIRef
    Plastic: URIRef
    PlasticBottle: URIRef
    PlasticCup: URIRef
    Pointing: URIRef
    Pot: URIRef
    PourContext: URIRef
    Pourable: URIRef
    Pouring: URIRef
    Releasing: URIRef
    Rice: URIRef
    RiceBag: URIRef
    RobotArm: URIRef
    Run: URIRef
    StaticContext: URIRef
    Substance: URIRef
    TemperatureValuePartition: URIRef
    ThinPlastic: URIRef
    ValuePartition: URIRef
    WAMArm: URIRef
    WAMGraspable: URIRef
    Water: URIRef
    WaterKettle: URIRef
    actsOn: URIRef
    attentionFile: URIRef
    blenderCup1: URIRef
    canBeHeldIn: URIRef
    canGrasp: URIRef
    canHold: URIRef
    canPour: URIRef
    canWithstandTemperature: URIRef
    captionText: URIRef
    centricBowl1: URIRef
    centricBowl2: URIRef
    centricMug1: URIRef
    centricMug2: URIRef
    centricMug3: URIRef
    centricMug4: URIRef
    cerealBox1: URIRef
    cerealBox2: URIRef
    clipIndex: URIRef
    confidence: URIRef
    contains: URIRef
    endFrame: URIRef
    endSeconds: URIRef
    fps: URIRef
    glassCup1: URIRef
    glassCup2: URIRef
    glassMug1: URIRef
    glassWaterKettle1: URIRef
    grasps: URIRef
    hardBottle1: URIRef
    hardWaterKettle1: URIRef
    hasAgent: URIRef
    hasDestination: URIRef
    hasInstrument: URIRef
    hasMaterial: URIRef
    hasParticipant: URIRef
    hasPatient: URIRef
    hasQuality: URIRef
    hasSource: URIRef
    hasTemperature: URIRef
    holds: URIRef
    humanHand1: URIRef
    inRun: URIRef
    intends: URIRef
    ironPan1: URIRef
    ironPot1: URIRef
    isGraspableBy: URIRef
    isTemperatureOf: URIRef
    kinova1: URIRef
    linkScore: URIRef
    milkCan1: URIRef
    moves: URIRef
    observedIn: URIRef
    oilBottle1: URIRef
    oilBottle2: URIRef
    paperCup1: URIRef
    pastaBox1: URIRef
    plasticBottle1: URIRef
    plasticBottle2: URIRef
    plasticBottle3: URIRef
    plasticBottle4: URIRef
    plasticCup1: URIRef
    pointsAt: URIRef
    pouredFrom: URIRef
    pouredInto: URIRef
    pours: URIRef
    presents: URIRef
    releases: URIRef
    riceBag1: URIRef
    startFrame: URIRef
    startSeconds: URIRef
    tokenProbabilities: URIRef
    wam1: URIRef
