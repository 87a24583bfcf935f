"""Writes ontology/robot_semantics.owl (RDF/XML) and the term list of kb/ontology/terms.py from the tables below.

    .venv/bin/python tools/build_ontology.py          # rewrite both files; the .owl file is committed

The committed .owl file is the source of truth that Protégé, owlready2 and rdflib read; this script is
how it was authored, so that a new object or action is one row in a table instead of hand-written XML.
"""
from __future__ import annotations

import re
import sys
from pathlib import Path

from rdflib import BNode, Graph, Literal, Namespace, URIRef
from rdflib.collection import Collection
from rdflib.namespace import DCTERMS, OWL, RDF, RDFS, SKOS, XSD

ROOT = Path(__file__).resolve().parents[1]
OWL_FILE = ROOT / "ontology" / "robot_semantics.owl"
NAMESPACE_FILE = ROOT / "kb" / "ontology" / "terms.py"

IRI = "https://w3id.org/rsk/onto"
VERSION = "0.1.0"
RS = Namespace(IRI + "#")
PROV = Namespace("http://www.w3.org/ns/prov#")
VANN = Namespace("http://purl.org/vocab/vann/")

g = Graph()
for prefix, ns in (("rs", RS), ("owl", OWL), ("rdfs", RDFS), ("skos", SKOS), ("dcterms", DCTERMS),
                   ("xsd", XSD), ("prov", PROV), ("vann", VANN)):
    g.bind(prefix, ns)


# --- small builders -------------------------------------------------------------------------------

def _list(items) -> BNode:
    head = BNode()
    Collection(g, head, list(items))
    return head


def _anonymous(kind: URIRef, *pairs) -> BNode:
    """A blank-node class expression: `[] a kind ; p1 o1 ; p2 o2 ...`."""
    node = BNode()
    g.add((node, RDF.type, kind))
    for predicate, obj in pairs:
        g.add((node, predicate, obj))
    return node


def some(prop: URIRef, filler) -> BNode:
    return _anonymous(OWL.Restriction, (OWL.onProperty, prop), (OWL.someValuesFrom, filler))


def only(prop: URIRef, filler) -> BNode:
    return _anonymous(OWL.Restriction, (OWL.onProperty, prop), (OWL.allValuesFrom, filler))


def and_(*classes) -> BNode:
    return _anonymous(OWL.Class, (OWL.intersectionOf, _list(classes)))


def or_(*classes) -> BNode:
    return _anonymous(OWL.Class, (OWL.unionOf, _list(classes)))


def annotate(term: URIRef, label: str, comment: str, tokens=(), alt=()) -> None:
    g.add((term, RDFS.label, Literal(label, lang="en")))
    g.add((term, RDFS.comment, Literal(comment, lang="en")))
    for token in tokens:  # command-language words: plain literals equal to the token
        g.add((term, SKOS.altLabel, Literal(token)))
    if tokens:  # the word a caption uses for the term (class -> word; linking is word -> term)
        g.add((term, RS.commandWord, Literal(tokens[0])))
    for name in alt:  # the authors' names for the same concept
        g.add((term, SKOS.altLabel, Literal(name)))


def cls(name: str, parents, label: str, comment: str, tokens=(), alt=()) -> URIRef:
    term = RS[name]
    g.add((term, RDF.type, OWL.Class))
    for parent in ([parents] if isinstance(parents, (URIRef, BNode)) else parents):
        g.add((term, RDFS.subClassOf, parent))
    annotate(term, label, comment, tokens, alt)
    return term


def sub(term: URIRef, *supers) -> None:
    for s in supers:
        g.add((term, RDFS.subClassOf, s))


def equiv(term: URIRef, expr) -> None:
    g.add((term, OWL.equivalentClass, expr))


def disjoint(*classes) -> None:
    if len(classes) == 2:
        g.add((classes[0], OWL.disjointWith, classes[1]))
        return
    node = BNode()
    g.add((node, RDF.type, OWL.AllDisjointClasses))
    g.add((node, OWL.members, _list(classes)))


def oprop(name, domain, range_, label, comment, tokens=(), alt=(), parent=None, inverse=None,
          characteristics=()) -> URIRef:
    term = RS[name]
    g.add((term, RDF.type, OWL.ObjectProperty))
    for c in characteristics:
        g.add((term, RDF.type, c))
    if domain is not None:
        g.add((term, RDFS.domain, domain))
    if range_ is not None:
        g.add((term, RDFS.range, range_))
    if parent is not None:
        g.add((term, RDFS.subPropertyOf, parent))
    if inverse is not None:
        g.add((term, OWL.inverseOf, inverse))
    annotate(term, label, comment, tokens, alt)
    return term


def dprop(name, domain, range_, label, comment, functional=False) -> URIRef:
    term = RS[name]
    g.add((term, RDF.type, OWL.DatatypeProperty))
    if functional:
        g.add((term, RDF.type, OWL.FunctionalProperty))
    g.add((term, RDFS.domain, domain))
    g.add((term, RDFS.range, range_))
    annotate(term, label, comment)
    return term


def individual(name, types, label, comment) -> URIRef:
    term = RS[name]
    g.add((term, RDF.type, OWL.NamedIndividual))
    for t in ([types] if isinstance(types, URIRef) else types):
        g.add((term, RDF.type, t))
    annotate(term, label, comment)
    return term


# --- ontology header ------------------------------------------------------------------------------

ONTO = URIRef(IRI)
g.add((ONTO, RDF.type, OWL.Ontology))
g.add((ONTO, OWL.versionIRI, URIRef(f"{IRI}/{VERSION}")))
g.add((ONTO, OWL.versionInfo, Literal(VERSION)))
g.add((ONTO, DCTERMS.title, Literal("Robot Semantics ontology", lang="en")))
g.add((ONTO, RDFS.label, Literal("Robot Semantics ontology", lang="en")))
g.add((ONTO, DCTERMS.description, Literal(
    "Objects, substances, materials, temperatures, manipulators and manipulation actions of the "
    "RS-RGBD robot and human manipulation videos, with the commonsense knowledge needed to check "
    "what a video captioner says (what can hold what, what withstands which temperature, which "
    "hand or arm can grasp what), and the vocabulary of rsk's time-stamped dynamic knowledge "
    "graph (runs, clips, models, confidence).", lang="en")))
g.add((ONTO, RDFS.comment, Literal(
    "Every word of the RS-RGBD command language is one term here, found by a skos:altLabel equal "
    "to the word. Written for HermiT (OWL 2 DL); see docs/ontology.md.", lang="en")))
g.add((ONTO, DCTERMS.license, URIRef("https://www.apache.org/licenses/LICENSE-2.0")))
g.add((ONTO, DCTERMS.creator, Literal("rsk contributors")))
g.add((ONTO, DCTERMS.source, URIRef("https://arxiv.org/abs/2003.01163")))
g.add((ONTO, VANN.preferredNamespacePrefix, Literal("rs")))
g.add((ONTO, VANN.preferredNamespaceUri, Literal(IRI + "#")))

for ap in (DCTERMS.title, DCTERMS.description, DCTERMS.license, DCTERMS.creator, DCTERMS.source,
           SKOS.altLabel, SKOS.exactMatch, SKOS.closeMatch, VANN.preferredNamespacePrefix,
           VANN.preferredNamespaceUri):
    g.add((ap, RDF.type, OWL.AnnotationProperty))

g.add((RS.commandWord, RDF.type, OWL.AnnotationProperty))
g.add((RS.commandWord, RDFS.subPropertyOf, SKOS.altLabel))
annotate(RS.commandWord, "command word",
    "The one word of the command language a caption uses for the term (a plain literal, also a "
    "skos:altLabel); the term's other altLabels are words that link to it as well.")

# foreign classes used as parents, declared so the file stays in OWL 2 DL without owl:imports
for term, label, comment in (
    (PROV.Activity, "activity", "PROV-O: something that occurs over a period of time and acts upon or with entities."),
    (PROV.SoftwareAgent, "software agent", "PROV-O: running software that bears responsibility for an activity."),
):
    g.add((term, RDF.type, OWL.Class))
    annotate(term, label, comment)


# --- top level ------------------------------------------------------------------------------------

PhysicalThing = cls("PhysicalThing", [], "physical thing",
    "Anything with a place in the scene: an object, a substance or a manipulator.", alt=["DomainThing"])
PhysicalObject = cls("PhysicalObject", PhysicalThing, "physical object",
    "A solid thing with boundaries of its own that can be grasped, moved or pointed at: a container or a manipulator.")
Substance = cls("Substance", PhysicalThing, "substance",
    "Matter without a shape of its own, held by a container: water, milk, oil, rice, cereal, pasta.")
ValuePartition = cls("ValuePartition", [], "value partition",
    "A quality split into disjoint values that cover it (the value-partition pattern).", alt=["Partition"])
Event = cls("Event", [], "event",
    "Something that happens over an interval of a video, observed in one or more clips.")
Action = cls("Action", Event, "action",
    "An event brought about by a manipulator; one class per action word of the command language. "
    "Its participants are given by the role properties hasAgent, hasPatient, hasSource, "
    "hasDestination and hasInstrument.")
Context = cls("Context", [], "context",
    "A situation of a manipulation task, characterised by the things it presents.")
Empty = cls("Empty", [], "empty",
    "Nothing: what an empty-handed manipulator moves. The patient of an empty move; not a "
    "physical thing.", tokens=["empty"])
Run = cls("Run", PROV.Activity, "run",
    "One execution of rsk over a video source; it generates the clips of a dynamic graph.")
Clip = cls("Clip", [], "clip",
    "A window of consecutive video frames that the captioner described with one command; also "
    "the name of the named graph that holds what the clip asserts.")
Model = cls("Model", PROV.SoftwareAgent, "model",
    "A captioning model checkpoint, identified by the hash of its file, to which clips are attributed.")
disjoint(PhysicalThing, ValuePartition, Event, Context, Empty, Run, Clip, Model)
disjoint(PhysicalObject, Substance)


# --- qualities: value partitions -------------------------------------------------------------------

MaterialPartition = cls("MaterialPartition", ValuePartition, "material",
    "What a container or utensil is made of, as a value partition: exactly one of centric, glass, "
    "hard, iron, paper, plastic, thin plastic and wood.")
TemperatureValuePartition = cls("TemperatureValuePartition", ValuePartition, "temperature",
    "How hot a substance is, as a value partition: exactly one of cold, hot and burning hot.")
disjoint(MaterialPartition, TemperatureValuePartition)

Centric = cls("Centric", MaterialPartition, "centric",
    "Ceramic (the dataset's word 'centric'), as in mugs and bowls; withstands cold and hot contents.")
Glass = cls("Glass", MaterialPartition, "glass",
    "Glass, as in cups, mugs and water kettles; withstands cold, hot and (kettle glass) burning-hot contents.")
Hard = cls("Hard", MaterialPartition, "hard",
    "Hard plastic, as in hard bottles, blender cups and electric kettles; withstands cold and hot contents.")
Iron = cls("Iron", MaterialPartition, "iron",
    "Iron, as in pots and pans; withstands any temperature, burning hot included.")
Paper = cls("Paper", MaterialPartition, "paper",
    "Paper or cardboard, as in paper cups, cereal and pasta boxes and milk cartons; withstands cold "
    "and hot contents but not burning-hot ones.")
Plastic = cls("Plastic", MaterialPartition, "plastic",
    "Soft plastic, as in disposable bottles and cups; withstands cold contents only.")
ThinPlastic = cls("ThinPlastic", MaterialPartition, "thin plastic",
    "Thin plastic film, as in rice bags; withstands cold contents only.")
Wood = cls("Wood", MaterialPartition, "wood",
    "Wood, as in wooden spoons; withstands any temperature a kitchen utensil meets, burning hot included.")
MATERIALS = (Centric, Glass, Hard, Iron, Paper, Plastic, ThinPlastic, Wood)
equiv(MaterialPartition, or_(*MATERIALS))
disjoint(*MATERIALS)

BurningHot = cls("BurningHot", TemperatureValuePartition, "burning hot",
    "Boiling or near boiling, too hot for paper or plastic.")
Cold = cls("Cold", TemperatureValuePartition, "cold",
    "Cold or at room temperature.")
Hot = cls("Hot", TemperatureValuePartition, "hot",
    "Hot, as a hot drink is served, but not boiling.")
TEMPERATURES = (BurningHot, Cold, Hot)
equiv(TemperatureValuePartition, or_(*TEMPERATURES))
disjoint(*TEMPERATURES)


# --- properties -----------------------------------------------------------------------------------

ROLE_RANGE = or_(PhysicalThing, Empty)

hasParticipant = oprop("hasParticipant", Event, ROLE_RANGE, "has participant",
    "Any role a thing plays in an event; the parent of the action role properties.",
    alt=["topActionRelation"])
hasAgent = oprop("hasAgent", Event, None, "has agent",
    "The manipulator that performs an action (the subject of a command).", parent=hasParticipant)
hasPatient = oprop("hasPatient", Action, ROLE_RANGE, "has patient",
    "The thing an action is done to: what is grasped, held, moved, released, pointed at, or the "
    "substance that is poured.", parent=hasParticipant)
hasSource = oprop("hasSource", Action, PhysicalObject, "has source",
    "Where an action starts from: the container a pour empties, the place a move starts at "
    "(the command word 'from').", tokens=["from"], parent=hasParticipant)
hasDestination = oprop("hasDestination", Action, PhysicalObject, "has destination",
    "Where an action ends: the container a pour fills, the place a move ends at (the command word 'to').",
    tokens=["to"], parent=hasParticipant)
hasInstrument = oprop("hasInstrument", Action, PhysicalObject, "has instrument",
    "An object used to perform an action, such as the container a substance is moved in.",
    parent=hasParticipant)

actsOn = oprop("actsOn", None, None, "acts on",
    "The paper's binary command edge from a manipulator to what it acts on; the parent of grasps, "
    "holds, pours, moves, releases, points at and intends.")
grasps = oprop("grasps", None, PhysicalObject, "grasps",
    "Binary command edge: the manipulator closes its grip on the object (command 'grasp').", parent=actsOn)
holds = oprop("holds", None, PhysicalObject, "holds",
    "Binary command edge: the manipulator keeps the object in its grip (command 'hold').", parent=actsOn)
pours = oprop("pours", None, Substance, "pours",
    "Binary command edge: the manipulator pours the substance (command 'pour').", parent=actsOn)
moves = oprop("moves", None, ROLE_RANGE, "moves",
    "Binary command edge: the manipulator moves the thing, or nothing (rs:Empty) for an empty move "
    "(command 'move').", parent=actsOn)
releases = oprop("releases", None, PhysicalObject, "releases",
    "Binary command edge: the manipulator opens its grip on the object (command 'release').", parent=actsOn)
pointsAt = oprop("pointsAt", None, PhysicalThing, "points at",
    "Binary command edge: the manipulator points at the thing (command 'point').", parent=actsOn)
intends = oprop("intends", None, PhysicalThing, "intends",
    "Binary command edge: the manipulator shows the intention to act on the thing (command 'intend').",
    parent=actsOn)

pouredFrom = oprop("pouredFrom", Substance, None, "poured from",
    "Pour edge: the container a substance is poured out of.")
pouredInto = oprop("pouredInto", Substance, None, "poured into",
    "Pour edge: the container a substance is poured into.")

canHold = oprop("canHold", None, Substance, "can hold",
    "Knowledge: the container is fit to hold the substance (its material withstands the "
    "substance's temperature).")
contains = oprop("contains", None, Substance, "contains",
    "The container holds the substance now (the command word 'with'); whatever a container "
    "contains it can hold.", tokens=["with"], alt=["hasFoodInsideGeneric"], parent=canHold)
canBeHeldIn = oprop("canBeHeldIn", Substance, None, "can be held in",
    "Knowledge: the substance can be held in the container (inverse of can hold).", inverse=canHold)
hasQuality = oprop("hasQuality", PhysicalThing, ValuePartition, "has quality",
    "A quality of a physical thing given as a value of a value partition; the parent of "
    "hasMaterial and hasTemperature.", alt=["topClassProperty"])
hasMaterial = oprop("hasMaterial", PhysicalObject, MaterialPartition, "has material",
    "The material a physical object is made of; one main material per object.",
    parent=hasQuality, characteristics=[OWL.FunctionalProperty])
hasTemperature = oprop("hasTemperature", Substance, TemperatureValuePartition, "has temperature",
    "The temperature of a substance; one value at a time.", alt=["hasGenericTemperature"],
    parent=hasQuality, characteristics=[OWL.FunctionalProperty])
isTemperatureOf = oprop("isTemperatureOf", TemperatureValuePartition, Substance, "is temperature of",
    "The substance that has this temperature (inverse of has temperature).", inverse=hasTemperature)
canWithstandTemperature = oprop("canWithstandTemperature", MaterialPartition, TemperatureValuePartition,
    "can withstand temperature",
    "Knowledge: the material keeps its shape with contents at that temperature.")
canGrasp = oprop("canGrasp", None, PhysicalObject, "can grasp",
    "Knowledge: the manipulator is able to grasp the object.")
isGraspableBy = oprop("isGraspableBy", PhysicalObject, None, "is graspable by",
    "Knowledge: the object can be grasped by the manipulator (inverse of can grasp).", inverse=canGrasp)
canPour = oprop("canPour", None, Substance, "can pour",
    "Knowledge: the manipulator is able to pour the substance.")
presents = oprop("presents", Context, PhysicalThing, "presents",
    "A thing that is present in a context.", alt=["hasEntityPresented", "topContextClassProperty"])
observedIn = oprop("observedIn", Event, Clip, "observed in",
    "The clip in which an event was seen; links the event back to its time interval.")
inRun = oprop("inRun", Clip, Run, "in run", "The run that produced the clip.")

# grasping something shows it can be grasped
g.add((grasps, RDFS.subPropertyOf, canGrasp))

# --- dynamic-graph data properties ----------------------------------------------------------------

confidence_range = BNode()
g.add((confidence_range, RDF.type, RDFS.Datatype))
g.add((confidence_range, OWL.onDatatype, XSD.double))
lo, hi = BNode(), BNode()
g.add((lo, XSD.minInclusive, Literal(0.0)))
g.add((hi, XSD.maxInclusive, Literal(1.0)))
g.add((confidence_range, OWL.withRestrictions, _list([lo, hi])))

clipIndex = dprop("clipIndex", Clip, XSD.integer, "clip index",
    "The 0-based position of the clip in its run.", functional=True)
startFrame = dprop("startFrame", Clip, XSD.integer, "start frame",
    "Index of the first frame of the clip in the video (inclusive).", functional=True)
endFrame = dprop("endFrame", Clip, XSD.integer, "end frame",
    "Index of the last frame of the clip in the video (inclusive).", functional=True)
startSeconds = dprop("startSeconds", Clip, XSD.double, "start seconds",
    "Time of the clip's first frame on the stream's clock, in seconds (for fast time filters).",
    functional=True)
endSeconds = dprop("endSeconds", Clip, XSD.double, "end seconds",
    "Time of the clip's last frame on the stream's clock, in seconds (for fast time filters).",
    functional=True)
fps = dprop("fps", or_(Clip, Run), XSD.double, "frames per second",
    "Frame rate of the video a clip or run was taken from.")
captionText = dprop("captionText", Clip, XSD.string, "caption text",
    "The command sentence the captioner produced for the clip.")
confidence = dprop("confidence", Clip, confidence_range, "confidence",
    "A probability between 0 and 1. Of a clip: that its caption is right (the model's sentence probability "
    "calibrated on held-out synthetic clips, or, for a clip named by perception, the product of its "
    "decisions' probabilities; 0 for a clip with no picture). Of a step: its clips' agreement with it; of an "
    "expectation: that it comes next; of a word sense: that the word stands for its class.")
familiarity = dprop("familiarity", Clip, confidence_range, "familiarity",
    "How like the captioning model's training frames the clip looks, between 0 and 1 (its whitened feature "
    "energy against the checkpoint's validation clips); 0 for a clip with no picture. Below 0.3 the clip is "
    "measured by perception. Absent where the checkpoint cannot tell.", functional=True)
noPicture = dprop("noPicture", Clip, XSD.boolean, "no picture",
    "True on a clip whose frames showed no scene: all blank, or noise (a covered lens, a dead feed, snow). "
    "Its caption is worth nothing (confidence 0). Absent on a clip that showed a scene.", functional=True)
namedBy = dprop("namedBy", Clip, XSD.string, "named by",
    "Who chose the clip's words: 'model' (the captioner's decoder) or 'perception' (measurements of an "
    "unfamiliar clip named through the ontology).", functional=True)
tokenProbabilities = dprop("tokenProbabilities", Clip, XSD.string, "token probabilities",
    "The probability of each caption token, as a JSON list of floats.")
anticipation = dprop("anticipation", Clip, XSD.string, "anticipation",
    "What the clip's agent is about to act on, in the captioner's words: for each action asked, the word "
    "the decoder would say after '<agent> <action>' and its probability, as a JSON list of "
    "[action, word, probability]; absent where the clip looks unfamiliar to the model.")
linkScore = dprop("linkScore", or_(PhysicalThing, Empty, Event), XSD.double, "link score",
    "How well the caption word matched the ontology term an entity or event is typed with "
    "(1.0 for an exact label match).")
attentionFile = dprop("attentionFile", Clip, XSD.string, "attention file",
    "Path of the file holding the clip's spatial attention maps.")


# --- substances -----------------------------------------------------------------------------------

Food = cls("Food", Substance, "food", "Something eaten or drunk.")
FluidFood = cls("FluidFood", Food, "fluid food", "A food that flows as a liquid: water, milk, oil and beverages.")
GranularFood = cls("GranularFood", Food, "granular food",
    "A dry food of small solid pieces that can be poured but is not a fluid: rice, cereal flakes, pasta.",
    alt=["HardFood"])
disjoint(FluidFood, GranularFood)
Pourable = cls("Pourable", Substance, "pourable substance",
    "A substance that can be poured: any fluid or granular food.")
equiv(Pourable, or_(FluidFood, GranularFood))

Water = cls("Water", FluidFood, "water", "Water (the older IROS word 'water').", tokens=["water"])
Milk = cls("Milk", FluidFood, "milk", "Milk (the older IROS word 'milk').", tokens=["milk"])
Oil = cls("Oil", FluidFood, "oil", "Cooking oil (the older IROS word 'oil').", tokens=["oil"])
Beverage = cls("Beverage", FluidFood, "beverage", "A drink other than water or milk, such as juice.",
               tokens=["beverage"])
disjoint(Water, Milk, Oil, Beverage)
Rice = cls("Rice", GranularFood, "rice", "Uncooked rice grains.", tokens=["rice"])
Cereal = cls("Cereal", GranularFood, "cereal flakes", "Breakfast cereal flakes.", tokens=["cereal_flake"])
Pasta = cls("Pasta", GranularFood, "pasta", "Dry pasta, poured from its box into a pot.", tokens=["pasta"])
disjoint(Rice, Cereal, Pasta)

TEMPERATURE_WORDS = {Cold: ("cold", "Cold"), Hot: ("hot", "Hot"), BurningHot: ("burning hot", "BurningHot")}
for base, word in ((Water, "water"), (Milk, "milk"), (Oil, "oil")):
    made = {}
    for temp, (phrase, prefix) in TEMPERATURE_WORDS.items():
        name = prefix + base.split("#")[-1]
        if name in ("BurningHotMilk", "BurningHotOil"):
            continue
        token = f"{phrase.replace(' ', '_')}_{word}"
        term = cls(name, base, f"{phrase} {word}",
                   f"{word.capitalize()} whose temperature is {phrase} (defined: {word} with a "
                   f"{phrase} temperature).", tokens=[token])
        equiv(term, and_(base, some(hasTemperature, temp)))
        made[temp] = term
    disjoint(*made.values())
BurningHotWater, HotWater, ColdWater = RS.BurningHotWater, RS.HotWater, RS.ColdWater

HotSubstance = cls("HotSubstance", Substance, "hot substance",
    "Defined: a substance whose temperature is hot.")
equiv(HotSubstance, and_(Substance, some(hasTemperature, Hot)))


# --- containers -----------------------------------------------------------------------------------

Container = cls("Container", PhysicalObject, "container", "An object that can hold a substance.")
Cup = cls("Cup", Container, "cup", "A small open container, usually to drink from.")
Mug = cls("Mug", Container, "mug", "A cup with a handle.")
Bowl = cls("Bowl", Container, "bowl", "A round open container.")
Bottle = cls("Bottle", Container, "bottle", "A container with a narrow neck.")
WaterKettle = cls("WaterKettle", Container, "water kettle", "A container to boil water in.")
Pot = cls("Pot", Container, "pot", "A deep cooking vessel.")
Pan = cls("Pan", Container, "pan", "A shallow cooking vessel.")
Box = cls("Box", Container, "box", "A container with flat sides, packaging dry food.")
Bag = cls("Bag", Container, "bag", "A flexible container, packaging dry food.")
Can = cls("Can", Container, "can", "A closed container for a drink such as milk (a carton).")
disjoint(Cup, Mug, Bowl, Bottle, WaterKettle, Pot, Pan, Box, Bag, Can)

MATERIAL_OF = {Centric: "centric", Glass: "glass", Hard: "hard", Iron: "iron", Paper: "paper",
               Plastic: "plastic", ThinPlastic: "thin plastic", Wood: "wooden"}


def made_of(name, parent, material, token, comment) -> URIRef:
    """A defined container class: parent ⊓ ∃hasMaterial.material."""
    word = parent.split("#")[-1]
    spaced = re.sub(r"(?<!^)([A-Z])", r" \1", word).lower()
    label = f"{MATERIAL_OF[material]} {spaced}"
    term = cls(name, parent, label, comment, tokens=[token] if token else [])
    equiv(term, and_(parent, some(hasMaterial, material)))
    return term


GlassCup = made_of("GlassCup", Cup, Glass, "glass_cup", "Defined: a cup made of glass.")
PaperCup = made_of("PaperCup", Cup, Paper, "paper_cup", "Defined: a cup made of paper.")
PlasticCup = made_of("PlasticCup", Cup, Plastic, None, "Defined: a cup made of soft plastic.")
BlenderCup = cls("BlenderCup", Cup, "blender cup", "The hard-plastic jug of a blender.", tokens=["blender_cup"])
sub(BlenderCup, some(hasMaterial, Hard))
disjoint(GlassCup, PaperCup, PlasticCup, BlenderCup)
CentricMug = made_of("CentricMug", Mug, Centric, "centric_mug", "Defined: a mug made of ceramic.")
GlassMug = made_of("GlassMug", Mug, Glass, "glass_mug", "Defined: a mug made of glass.")
CentricBowl = made_of("CentricBowl", Bowl, Centric, "centric_bowl", "Defined: a bowl made of ceramic.")
HardBottle = made_of("HardBottle", Bottle, Hard, "hard_bottle", "Defined: a bottle made of hard plastic.")
PlasticBottle = made_of("PlasticBottle", Bottle, Plastic, "plastic_bottle",
                        "Defined: a bottle made of soft plastic.")
disjoint(HardBottle, PlasticBottle)
OilBottle = cls("OilBottle", Bottle, "oil bottle",
    "A bottle made to hold cooking oil, whatever its material.", tokens=["oil_bottle"])
sub(OilBottle, some(canHold, Oil))
GlassWaterKettle = made_of("GlassWaterKettle", WaterKettle, Glass, "glass_water_kettle",
                           "Defined: a water kettle made of glass.")
HardWaterKettle = made_of("HardWaterKettle", WaterKettle, Hard, "hard_water_kettle",
                          "Defined: a water kettle made of hard plastic.")
IronPot = made_of("IronPot", Pot, Iron, "iron_pot", "Defined: a pot made of iron.")
IronPan = made_of("IronPan", Pan, Iron, "iron_pan", "Defined: a pan made of iron.")
CerealBox = cls("CerealBox", Box, "cereal box", "A paper box made to hold cereal flakes.", tokens=["cereal_box"])
sub(CerealBox, some(hasMaterial, Paper), some(canHold, Cereal))
PastaBox = cls("PastaBox", Box, "pasta box", "A paper box made to hold pasta.", tokens=["pasta_box"])
sub(PastaBox, some(hasMaterial, Paper), some(canHold, Pasta))
disjoint(CerealBox, PastaBox)
RiceBag = cls("RiceBag", Bag, "rice bag", "A thin-plastic bag made to hold rice.", tokens=["rice_bag"])
sub(RiceBag, some(hasMaterial, ThinPlastic), some(canHold, Rice))
MilkCan = cls("MilkCan", Can, "milk can", "A paper carton made to hold milk.", tokens=["milk_can"])
sub(MilkCan, some(hasMaterial, Paper), some(canHold, Milk))
for kettle in (GlassWaterKettle, HardWaterKettle):
    sub(kettle, some(canHold, Water))

# a glass cup can hold hot water
sub(GlassCup, some(canHold, HotWater))
sub(GlassMug, some(canHold, HotWater))
sub(CentricMug, some(canHold, HotWater))

# What a material withstands. The closed (only) axioms on paper and plastics are what makes a paper
# cup with burning-hot water, or a plastic bottle with hot water, a contradiction.
WITHSTANDS = {
    Centric: (Cold, Hot), Glass: (Cold, Hot, BurningHot), Hard: (Cold, Hot),
    Iron: (Cold, Hot, BurningHot), Paper: (Cold, Hot), Plastic: (Cold,), ThinPlastic: (Cold,),
    Wood: (Cold, Hot, BurningHot),
}
for material, temps in WITHSTANDS.items():
    sub(material, *(some(canWithstandTemperature, t) for t in temps))
for material in (Paper, Plastic, ThinPlastic):
    temps = WITHSTANDS[material]
    sub(material, only(canWithstandTemperature, temps[0] if len(temps) == 1 else or_(*temps)))

# The commonsense rule behind the closed axioms, with an atomic left-hand side so that HermiT absorbs it
# deterministically: whatever has temperature T, every container that can hold (or contains) it is
# made only of materials that withstand T.
for temp in TEMPERATURES:
    sub(temp, only(isTemperatureOf, only(canBeHeldIn, only(hasMaterial, some(canWithstandTemperature, temp)))))


# --- manipulators ---------------------------------------------------------------------------------

Manipulator = cls("Manipulator", PhysicalObject, "manipulator",
    "A hand or robot arm that grasps, holds, moves, pours and releases things.", alt=["Operator"])
disjoint(Manipulator, Container)
RobotArm = cls("RobotArm", Manipulator, "robot arm",
    "A robot manipulator arm with a gripper or hand. The words 'robot' and 'robot_arm' name an arm "
    "whose make cannot be told; a known make is one of the subclasses.",
    tokens=["robot", "robot_arm"], alt=["robotic arm", "robot manipulator"])
HumanHand = cls("HumanHand", Manipulator, "human hand",
    "A person's hand: the manipulator of a person (the word 'human'), bare or working a hand-held tool.",
    tokens=["human", "hand", "person"])
WAMArm = cls("WAMArm", RobotArm, "WAM arm", "The Barrett WAM arm with its hand.", tokens=["wam"])
KinovaArm = cls("KinovaArm", RobotArm, "Kinova arm", "A Kinova arm with its gripper.", tokens=["kinova"])
disjoint(HumanHand, RobotArm)
disjoint(WAMArm, KinovaArm)

GRASPS = {
    HumanHand: (BlenderCup, CentricBowl, CentricMug, CerealBox, GlassCup, GlassMug, GlassWaterKettle,
                HardBottle, HardWaterKettle, IronPan, IronPot, MilkCan, OilBottle, PaperCup, PastaBox,
                PlasticBottle, PlasticCup, RiceBag),
    WAMArm: (BlenderCup, CentricMug, GlassCup, GlassMug, HardBottle, MilkCan, OilBottle, PlasticBottle,
             PlasticCup),
    KinovaArm: (CentricMug, GlassCup, GlassMug, HardBottle, MilkCan, PaperCup, PlasticBottle, PlasticCup),
}
# Stated on the object side only (X ⊑ ∃isGraspableBy.H): the same facts also stated on the hand side
# (H ⊑ ∃canGrasp.X) made HermiT's classification 5x slower for no new subsumption.
for hand, objects in GRASPS.items():
    for o in objects:
        sub(o, some(isGraspableBy, hand))
sub(Manipulator, some(canGrasp, PhysicalObject))
for hand, name, label in ((HumanHand, "HumanGraspable", "graspable by a human hand"),
                          (WAMArm, "WAMGraspable", "graspable by the WAM arm"),
                          (KinovaArm, "KinovaGraspable", "graspable by a Kinova arm")):
    term = cls(name, PhysicalObject, label, f"Defined: a physical object that is {label}.")
    equiv(term, and_(PhysicalObject, some(isGraspableBy, hand)))

# command edges and abilities start at a manipulator
for edge in (actsOn, grasps, holds, pours, moves, releases, pointsAt, intends, canGrasp, canPour):
    g.add((edge, RDFS.domain, Manipulator))
g.add((actsOn, RDFS.range, ROLE_RANGE))
g.add((contains, RDFS.domain, Container))
g.add((hasAgent, RDFS.range, Manipulator))
g.add((canHold, RDFS.domain, Container))
g.add((canBeHeldIn, RDFS.range, Container))
g.add((pouredFrom, RDFS.range, Container))
g.add((pouredInto, RDFS.range, Container))
g.add((isGraspableBy, RDFS.range, Manipulator))


# --- actions --------------------------------------------------------------------------------------

Grasping = cls("Grasping", Action, "grasping",
    "The agent closes its grip on an object (command 'grasp').", tokens=["grasp"])
sub(Grasping, only(hasPatient, PhysicalObject))
Releasing = cls("Releasing", Action, "releasing",
    "The agent opens its grip and lets go of an object (command 'release').", tokens=["release"])
sub(Releasing, only(hasPatient, PhysicalObject))
Holding = cls("Holding", Action, "holding",
    "The agent keeps an object in its grip (command 'hold'); what the object contains is given with 'with'.",
    tokens=["hold"])
sub(Holding, only(hasPatient, PhysicalObject))
Pouring = cls("Pouring", Action, "pouring",
    "The agent pours a substance out of a source container into a destination (command 'pour ... from ... to').",
    tokens=["pour"])
# a pour's source is a container holding something pourable (a fluid or a granular food)
sub(Pouring, only(hasPatient, Pourable), only(hasSource, and_(Container, some(contains, Pourable))),
    only(hasDestination, Container))
Moving = cls("Moving", Action, "moving",
    "The agent moves an object, or its empty hand (command 'move').", tokens=["move"])
EmptyMoving = cls("EmptyMoving", Moving, "empty moving",
    "The agent moves without holding anything (command 'empty_move', formerly 'move empty').",
    tokens=["empty_move"])
equiv(EmptyMoving, and_(Moving, some(hasPatient, Empty)))
sub(EmptyMoving, only(hasPatient, Empty))
Pointing = cls("Pointing", Action, "pointing",
    "The agent points at a thing, such as the target of the next action (command 'point').", tokens=["point"])
sub(Pointing, only(hasPatient, PhysicalThing))
Intending = cls("Intending", Action, "intending",
    "The agent shows the intention to act on a thing, before acting (command 'intend').", tokens=["intend"])
sub(Intending, only(hasPatient, PhysicalThing))
NoAction = cls("NoAction", Action, "no action",
    "Nothing task-relevant happens in the clip (command 'none').", tokens=["none"])
sub(NoAction, only(hasPatient, Empty))
for action in (Grasping, Releasing, Holding, Pouring, Moving, Pointing, Intending):
    sub(action, some(hasAgent, Manipulator))
disjoint(Grasping, Releasing, Holding, Pouring, Moving, Pointing, Intending, NoAction)


# --- action signatures ----------------------------------------------------------------------------
# What rsk reads of an action (kb/ontology/index.py): the roles it takes are the role properties its
# restrictions name (inherited ones included), the roles it needs are its `some` restrictions, and the
# binary edges it yields are the annotations below. Adding an action is a class above with its
# restrictions, a row here, and one grammar entry in kb/ontology/command.py (docs/ontology.md).

def aprop(name, label, comment) -> URIRef:
    term = RS[name]
    g.add((term, RDF.type, OWL.AnnotationProperty))
    annotate(term, label, comment)
    return term


agentEdge = aprop("agentEdge", "agent edge",
    "Action signature: the paper's binary edge the action yields from its agent to its patient "
    "(grasping yields grasps).")
sourceEdge = aprop("sourceEdge", "source edge",
    "Action signature: the edge the action yields from its patient to its source (pouring yields poured from).")
destinationEdge = aprop("destinationEdge", "destination edge",
    "Action signature: the edge the action yields from its patient to its destination (pouring yields "
    "poured into).")

# every pour has a pourable patient, a source and a destination container; a move moves a thing or nothing
sub(Pouring, some(hasPatient, Pourable), some(hasSource, Container), some(hasDestination, Container))
sub(Moving, only(hasPatient, or_(PhysicalThing, Empty)))

SIGNATURES = [  # action, its agent -> patient edge, {annotation: edge from the patient to that role}
    (Grasping, grasps, {}),
    (Releasing, releases, {}),
    (Holding, holds, {}),
    (Pouring, pours, {sourceEdge: pouredFrom, destinationEdge: pouredInto}),
    (Moving, moves, {}),
    (Pointing, pointsAt, {}),
    (Intending, intends, {}),
]
for action, edge, role_edges in SIGNATURES:
    g.add((action, agentEdge, edge))
    for annotation, role_edge in role_edges.items():
        g.add((action, annotation, role_edge))


# --- the state a temporal rule reads ----------------------------------------------------------------
# Written into every clip by rsk.kb.graph.state, so each commonsense rule over time is a local SHACL
# constraint on one clip and its state (shapes/commonsense.ttl).

ClipState = cls("ClipState", [], "clip state",
    "What the manipulators of a run held, and what they had last done to each thing, when a clip "
    "started: the state the commonsense rules over time read.")
GripState = cls("GripState", [], "grip state",
    "One manipulator's history with one thing before a clip: the clip indices of its last grasp, "
    "hold and release of it in the same run, and whether it held the thing when the clip started.")
disjoint(ClipState, GripState, PhysicalThing, Event, Clip, Run)
startState = oprop("startState", Clip, ClipState, "start state",
    "The state of the clip's run when the clip started.", characteristics=[OWL.FunctionalProperty])
grip = oprop("grip", ClipState, GripState, "grip",
    "One manipulator's history with one thing, part of a clip's start state.")
gripAgent = oprop("gripAgent", GripState, Manipulator, "grip agent",
    "The manipulator a grip state is about.", characteristics=[OWL.FunctionalProperty])
gripObject = oprop("gripObject", GripState, PhysicalThing, "grip object",
    "The thing a grip state is about.", characteristics=[OWL.FunctionalProperty])
lastGraspIndex = dprop("lastGraspIndex", GripState, XSD.integer, "last grasp index",
    "The clip index of the manipulator's last grasp of the thing before the clip (absent: none).",
    functional=True)
lastHoldIndex = dprop("lastHoldIndex", GripState, XSD.integer, "last hold index",
    "The clip index of the manipulator's last hold of the thing before the clip (absent: none).",
    functional=True)
lastReleaseIndex = dprop("lastReleaseIndex", GripState, XSD.integer, "last release index",
    "The clip index of the manipulator's last release of the thing before the clip (absent: none).",
    functional=True)
held = dprop("held", GripState, XSD.boolean, "held at start",
    "True when the manipulator held the thing as the clip started: grasped or held and not "
    "released since.", functional=True)


# --- task model: steps, their grammar, tasks (issue 19; rsk.kb.episodes reads this section) -------
# Which step may follow which is stated as OWL axioms on the action classes (A ⊑ ∀directlyFollowedBy.(B ⊔ ...)),
# so HermiT checks a step sequence against it. What the agent's hand does (free before, holding after, and
# through which role the held object is named) cannot be said in OWL DL, since it ties the roles of two
# events together; it is given as annotations that the decoder of rsk.kb.episodes reads.

directlyFollowedBy = oprop("directlyFollowedBy", Event, Event, "directly followed by",
    "Task model: the next step of the activity, with no other step between (a step is an event "
    "found by smoothing consecutive clips). The successors an action class allows are its axioms "
    "on this property.")
hasStep = oprop("hasStep", Action, Action, "has step",
    "Task model: a step (an action) that is part of a task.")
handBefore = RS.handBefore
handAfter = RS.handAfter
heldVia = RS.heldVia
for ap, label, comment in (
    (handBefore, "hand before", "Task model: the state the agent's hand must be in when a step of this "
     "action class starts: 'free' (holding nothing), 'holding' (holding the step's object) or 'any'."),
    (handAfter, "hand after", "Task model: the state the agent's hand is in after a step of this action "
     "class: 'free', 'holding' (the step's object) or 'same' (as before)."),
    (heldVia, "held via", "Task model: the role property through which a step of this action class "
     "names the object in the agent's hand (rs:hasPatient for grasp, hold, move and release; rs:hasSource "
     "for a pour); the same object must be meant from the grasp to the release."),
):
    g.add((ap, RDF.type, OWL.AnnotationProperty))
    annotate(ap, label, comment)

ObjectMoving = cls("ObjectMoving", Moving, "moving an object",
    "Defined: a move of an object the agent holds (command 'move O'), as opposed to an empty move.")
equiv(ObjectMoving, and_(Moving, some(hasPatient, PhysicalObject)))
disjoint(ObjectMoving, EmptyMoving)

HAND = {  # action class: (hand before, hand after, role naming the held object)
    EmptyMoving: ("free", "free", None), Pointing: ("free", "free", None), Intending: ("free", "free", None),
    NoAction: ("any", "same", None), Grasping: ("free", "holding", hasPatient),
    Holding: ("holding", "holding", hasPatient), ObjectMoving: ("holding", "holding", hasPatient),
    Pouring: ("holding", "holding", hasSource), Releasing: ("holding", "free", hasPatient),
}
for action, (before, after, via) in HAND.items():
    g.add((action, handBefore, Literal(before)))
    g.add((action, handAfter, Literal(after)))
    if via is not None:
        g.add((action, heldVia, via))

# The grammar: what may directly follow each action. Free-hand steps lead to a grasp, a point or another
# agent's step; in-hand steps alternate until the release. A step never follows itself with the same
# words (consecutive clips that say the same thing are one step), but an empty move may follow an empty
# move of another agent.
FOLLOWS = {
    EmptyMoving: (EmptyMoving, Grasping, Pointing, Intending, NoAction),
    Pointing: (EmptyMoving, Grasping, Intending, NoAction),
    Intending: (EmptyMoving, Grasping, Pointing, NoAction),
    Grasping: (Holding, ObjectMoving, Pouring, Releasing),
    Holding: (ObjectMoving, Pouring, Releasing),
    ObjectMoving: (Holding, Pouring, Releasing),
    Pouring: (ObjectMoving, Holding, Releasing),
    Releasing: (EmptyMoving, Grasping, Pointing, Intending, NoAction),
    NoAction: (EmptyMoving, Grasping, Pointing, Intending, Holding, ObjectMoving, Pouring, Releasing, NoAction),
}
for action, successors in FOLLOWS.items():
    sub(action, only(directlyFollowedBy, successors[0] if len(successors) == 1 else or_(*successors)))

Task = cls("Task", Action, "task",
    "Task model: an activity of one agent made of consecutive steps towards one goal, such as pouring "
    "a substance from one container into another; its steps are given by rs:hasStep.")
PouringTask = cls("PouringTask", Task, "pouring task",
    "Defined: a task with a pouring step. Typically: reach (empty move), grasp the source, hold, move "
    "it to the destination, pour, move back, release. Its agent, source, destination and substance "
    "(rs:hasPatient) are those of its pour.")
equiv(PouringTask, and_(Task, some(hasStep, Pouring)))
TransportTask = cls("TransportTask", Task, "transport task",
    "Defined: a task in which the agent grasps an object; it holds and moves it, then releases it.")
equiv(TransportTask, and_(Task, some(hasStep, Grasping)))
sub(PouringTask, TransportTask)
PointingTask = cls("PointingTask", Task, "pointing task",
    "Defined: a task with a pointing step: the agent reaches out, points at the target (rs:hasPatient) "
    "and withdraws, showing what is to be acted on next.")
equiv(PointingTask, and_(Task, some(hasStep, Pointing)))

Step = cls("Step", [], "step",
    "A stretch of consecutive clips that say the same thing once flicker is smoothed out: one step of a "
    "task, with an OWL-Time interval, derived (prov:wasDerivedFrom) from its clips; also the name of the "
    "named graph that holds what the step asserts.")
Expectation = cls("Expectation", [], "expectation",
    "What is expected to happen next after a clip or a step: the next step's command, action class and "
    "object, with a probability (rs:confidence).")
disjoint(Step, Expectation)
expectedNext = oprop("expectedNext", or_(Clip, Step), Expectation, "expected next",
    "The step expected to follow this clip's or step's current step, from the ontology's task grammar "
    "and transition statistics learned from training annotations.")
inStep = oprop("inStep", Event, Step, "in step", "The step whose named graph asserts this event.")
expectedAction = RS.expectedAction
g.add((expectedAction, RDF.type, OWL.AnnotationProperty))
annotate(expectedAction, "expected action", "The action class of the expected next step.")
expectedObject = oprop("expectedObject", Expectation, PhysicalThing, "expected object",
    "The entity the expected next step acts on (the held or pointed object; nothing for an empty move).")
expectedAgent = oprop("expectedAgent", Expectation, Manipulator, "expected agent",
    "The manipulator expected to perform the next step.")
stepIndex = dprop("stepIndex", Step, XSD.integer, "step index",
    "The 0-based position of the step in its run.", functional=True)
expectedCommand = dprop("expectedCommand", Expectation, XSD.string, "expected command",
    "The expected next step as a command-language sentence.")
disjoint(Step, Event)
disjoint(Step, Clip)
disjoint(Expectation, Event)
disjoint(Expectation, Clip)
# --- word senses: what each word of a clip's caption stands for, and how sure that is --------------
WordSense = cls("WordSense", [], "word sense",
    "One word of a clip's caption, the ontology class it stands for (rs:denotes) and the recogniser's "
    "confidence in that (rs:confidence): a generic word (bottle) records that only the generic class had "
    "enough evidence, a specific one (water_bottle) that the specific class had.")
disjoint(WordSense, Clip)
disjoint(WordSense, Event)
hasWordSense = oprop("hasWordSense", Clip, WordSense, "has word sense",
    "A word of the clip's caption with the class it stands for.")
senseWord = dprop("senseWord", WordSense, XSD.string, "word", "The caption word itself.")
wordPosition = dprop("wordPosition", WordSense, XSD.integer, "word position",
    "The 0-based position of the word in the caption.", functional=True)
denotes = RS.denotes
g.add((denotes, RDF.type, OWL.AnnotationProperty))
annotate(denotes, "denotes", "The ontology class (its IRI) a caption word stands for.")

# Steps (and tasks) carry the same time, frame, run, text and confidence properties as clips, so one query pattern
# reads either layer: those properties' domains become unions (a domain is a conjunction in OWL).
for prop, domain in ((RS.startSeconds, or_(Clip, Step, Task)), (RS.endSeconds, or_(Clip, Step, Task)),
                     (RS.startFrame, or_(Clip, Step)), (RS.endFrame, or_(Clip, Step)),
                     (RS.inRun, or_(Clip, Step, Task)), (RS.captionText, or_(Clip, Step)),
                     (RS.confidence, or_(Clip, Step, Expectation, WordSense))):
    g.remove((prop, RDFS.domain, Clip))
    g.add((prop, RDFS.domain, domain))


# --- contexts -------------------------------------------------------------------------------------

PourContext = cls("PourContext", Context, "pour context",
    "A scene set up for pouring: a manipulator, a container and something pourable.")
sub(PourContext, some(presents, Container), some(presents, Pourable), some(presents, Manipulator))
StaticContext = cls("StaticContext", Context, "static context",
    "A scene in which things are present but nothing is being done to them.")
sub(StaticContext, some(presents, PhysicalThing))
disjoint(PourContext, StaticContext)


# --- open-world manipulators and their end effectors ------------------------------------------------
# One class per make of arm (a camera seldom tells a UR5 from a UR10, or an xArm6 from an xArm7): the
# model names people use are skos:altLabels of the make, and `robot` (RobotArm) is the word for an
# arm whose make cannot be told.

EndEffector = cls("EndEffector", PhysicalObject, "end effector",
    "The part at the end of a manipulator that touches and holds what is grasped: a robot's gripper "
    "or hand, a person's hand, or the hand-held gripper a person works.", tokens=["end_effector"])
sub(HumanHand, EndEffector)
ParallelGripper = cls("ParallelGripper", EndEffector, "parallel gripper",
    "A robot gripper with two jaws that close in parallel (the Franka Hand, a Robotiq 2F, the xArm "
    "Gripper), with rigid or fin-ray fingers.", tokens=["parallel_gripper", "two_finger_gripper"],
    alt=["parallel-jaw gripper", "Franka Hand", "Robotiq 2F-85"])
DexterousHand = cls("DexterousHand", EndEffector, "dexterous hand",
    "A robot hand with three or more jointed fingers (the Barrett Hand, Allegro, Shadow or an "
    "anthropomorphic hand).", tokens=["dexterous_hand", "robot_hand"],
    alt=["multi-fingered hand", "anthropomorphic hand", "Barrett Hand", "Allegro Hand", "Shadow Hand"])
HandHeldGripper = cls("HandHeldGripper", EndEffector, "hand-held gripper",
    "A grasping tool that a person holds and closes by a trigger: a reacher-grabber, or the "
    "parallel-jaw gripper of a hand-held demonstration rig (UMI style). The person is the "
    "manipulator; the tool is its end effector.", tokens=["hand_held_gripper", "grabber"],
    alt=["reacher-grabber", "UMI gripper", "pick-up tool"])
disjoint(ParallelGripper, DexterousHand, HandHeldGripper, HumanHand)

hasEndEffector = oprop("hasEndEffector", Manipulator, EndEffector, "has end effector",
    "The gripper or hand a manipulator grasps with; a person's hand is its own end effector or "
    "works a hand-held gripper.")
isEndEffectorOf = oprop("isEndEffectorOf", EndEffector, Manipulator, "is end effector of",
    "The manipulator that grasps with this gripper or hand (inverse of has end effector).",
    inverse=hasEndEffector)
sub(HandHeldGripper, some(isEndEffectorOf, HumanHand))
sub(RobotArm, some(hasEndEffector, EndEffector))
sub(WAMArm, some(hasEndEffector, DexterousHand))

FrankaArm = cls("FrankaArm", RobotArm, "Franka arm",
    "A 7-joint arm of Franka Robotics (Franka Emika Panda, Franka Research 3): white links, "
    "usually with the Franka Hand parallel gripper.",
    tokens=["franka", "panda", "fr3", "franka_panda"],
    alt=["Franka Emika Panda", "Franka Research 3", "Franka Emika"])
URArm = cls("URArm", RobotArm, "UR arm",
    "A 6-joint arm of Universal Robots (UR3, UR5, UR10, UR16 and their e-series): grey links "
    "with blue joint caps, carrying a gripper or hand of the user's choice.",
    tokens=["ur_arm", "ur", "ur3", "ur5", "ur10", "ur16", "ur3e", "ur5e", "ur10e", "ur16e"],
    alt=["Universal Robots arm", "Universal Robots UR"])
XArm = cls("XArm", RobotArm, "xArm",
    "A 5-, 6- or 7-joint arm of UFACTORY (xArm 5, xArm 6, xArm 7), usually with the xArm parallel "
    "gripper.", tokens=["xarm", "xarm5", "xarm6", "xarm7"], alt=["UFACTORY xArm", "xArm 7"])
MORE_WORDS = {KinovaArm: (["jaco", "gen3", "kinova_gen3"], ["Kinova Gen3", "Kinova Jaco"]),
         WAMArm: (["barrett_wam"], ["Barrett WAM"])}
for term, (tokens, alt) in MORE_WORDS.items():
    for word in [*tokens, *alt]:
        g.add((term, SKOS.altLabel, Literal(word)))
disjoint(FrankaArm, URArm, XArm, WAMArm, KinovaArm)


# --- kitchen objects that ImageNet knows -------------------------------------------------------------
# Placed by what they are for and their shape in our taxonomy (a saucepan is a deep Pot, not WordNet's
# pan; a teapot is a PouringVessel, not WordNet's cooking pot); each carries its WordNet synset below.

for term, tokens in ((Container, ["container"]), (Cup, ["cup"]), (Mug, ["mug"]), (Bowl, ["bowl"]),
                     (Bottle, ["bottle"]), (WaterKettle, ["kettle"]), (Pot, ["pot"]), (Pan, ["pan"]),
                     (Box, ["box"]), (Bag, ["bag"]), (Can, ["can"])):
    for token in tokens:
        g.add((term, SKOS.altLabel, Literal(token)))
    if g.value(term, RS.commandWord) is None:
        g.add((term, RS.commandWord, Literal(tokens[0])))

PouringVessel = cls("PouringVessel", Container, "pouring vessel",
    "A vessel with a handle and a spout or lip, made to pour a liquid from: a kettle, teapot, "
    "coffeepot, pitcher or watering can.", tokens=["pouring_vessel"])
sub(WaterKettle, PouringVessel)
Teapot = cls("Teapot", PouringVessel, "teapot", "A pot with a spout and a handle in which tea is brewed and poured.",
             tokens=["teapot"])
sub(Teapot, some(canHold, HotWater))
Coffeepot = cls("Coffeepot", PouringVessel, "coffeepot", "A tall pot in which coffee is brewed and poured.",
                tokens=["coffeepot", "coffee_pot"])
sub(Coffeepot, some(canHold, Beverage))
Pitcher = cls("Pitcher", PouringVessel, "pitcher",
    "An open vessel with a handle and a lip or spout, to pour water, milk or juice at the table.",
    tokens=["pitcher", "ewer"])
sub(Pitcher, some(canHold, FluidFood))
WateringCan = cls("WateringCan", PouringVessel, "watering can",
    "A can with a handle and a long spout ending in a rose, to sprinkle water over plants.",
    tokens=["watering_can"])
sub(WateringCan, some(canHold, Water))
disjoint(WaterKettle, Teapot, Coffeepot, Pitcher, WateringCan)

Plate = cls("Plate", Container, "plate", "A flat dish from which food is eaten or served.", tokens=["plate"])
sub(Plate, some(canHold, Food))
Bucket = cls("Bucket", Container, "bucket", "A round vessel open at the top with a handle, to carry water.",
             tokens=["bucket", "pail"])
sub(Bucket, some(canHold, Water))
Packet = cls("Packet", Container, "packet",
    "A small package of dry food or goods: a sachet, a paper packet or a bag of crisps.", tokens=["packet"])
sub(Packet, some(canHold, GranularFood))
disjoint(PouringVessel, Plate, Bucket, Cup, Mug, Bowl, Bottle, Pot, Pan, Box, Bag, Can)

WaterBottle = cls("WaterBottle", Bottle, "water bottle", "A bottle made to hold drinking water.",
                  tokens=["water_bottle"])
sub(WaterBottle, some(canHold, Water))
PopBottle = cls("PopBottle", Bottle, "pop bottle", "A bottle of plastic or glass made to hold a soft drink.",
                tokens=["pop_bottle", "soda_bottle"])
sub(PopBottle, some(canHold, Beverage), some(hasMaterial, or_(Plastic, Glass)))
WineBottle = cls("WineBottle", Bottle, "wine bottle", "A glass bottle made to hold wine.",
                 tokens=["wine_bottle"])
sub(WineBottle, some(canHold, Beverage), some(hasMaterial, Glass))
BeerBottle = cls("BeerBottle", Bottle, "beer bottle", "A glass bottle made to hold beer.",
                 tokens=["beer_bottle"])
sub(BeerBottle, some(canHold, Beverage), some(hasMaterial, Glass))
PillBottle = cls("PillBottle", Bottle, "pill bottle", "A small bottle of hard plastic or glass for pills or tablets.",
                 tokens=["pill_bottle"])
sub(PillBottle, some(hasMaterial, or_(Hard, Glass)))
disjoint(WaterBottle, PopBottle, WineBottle, BeerBottle, PillBottle, OilBottle)
Jug = cls("Jug", Bottle, "jug", "A large bottle with a narrow mouth and a handle.", tokens=["jug"])
WaterJug = cls("WaterJug", Jug, "water jug", "A jug made to hold water.", tokens=["water_jug"])
sub(WaterJug, some(canHold, Water))
WhiskeyJug = cls("WhiskeyJug", Jug, "whiskey jug", "A stoneware or glass jug made to hold whiskey.",
                 tokens=["whiskey_jug"])
sub(WhiskeyJug, some(canHold, Beverage), some(hasMaterial, or_(Centric, Glass)))
disjoint(WaterJug, WhiskeyJug)

MeasuringCup = cls("MeasuringCup", Cup, "measuring cup",
    "A graduated cup to measure liquid or granular ingredients.", tokens=["measuring_cup"])
sub(MeasuringCup, some(canHold, Pourable))
BeerGlass = cls("BeerGlass", Cup, "beer glass", "A large drinking glass for beer; a glass cup.",
                tokens=["beer_glass"])
sub(BeerGlass, some(hasMaterial, Glass), some(canHold, Beverage))
Goblet = cls("Goblet", Cup, "goblet", "A drinking glass with a base and a stem; a glass cup.", tokens=["goblet"])
sub(Goblet, some(hasMaterial, Glass), some(canHold, Beverage))
CoffeeMug = cls("CoffeeMug", Mug, "coffee mug", "A mug made to serve coffee or tea.", tokens=["coffee_mug"])
sub(CoffeeMug, some(canHold, Beverage))
MixingBowl = cls("MixingBowl", Bowl, "mixing bowl", "A large bowl in which ingredients are mixed.",
                 tokens=["mixing_bowl"])
sub(MixingBowl, some(canHold, Pourable))
SoupBowl = cls("SoupBowl", Bowl, "soup bowl", "A bowl from which soup is eaten.", tokens=["soup_bowl"])
sub(SoupBowl, some(canHold, FluidFood))
disjoint(MixingBowl, SoupBowl)

Caldron = cls("Caldron", Pot, "caldron", "A very large pot in which water or food is boiled.",
              tokens=["caldron", "cauldron"])
sub(Caldron, some(canHold, Water))
DutchOven = cls("DutchOven", Pot, "Dutch oven", "A heavy lidded cooking pot of cast iron or earthenware, for stews.",
                tokens=["dutch_oven"])
sub(DutchOven, some(hasMaterial, or_(Iron, Centric)))
Saucepan = cls("Saucepan", Pot, "saucepan",
    "A deep cooking vessel with one long handle, usually with a lid, for boiling or stewing "
    "(deep, so a Pot here, where WordNet calls it a pan).", tokens=["saucepan"])
sub(Saucepan, some(canHold, Water))
disjoint(Caldron, DutchOven, Saucepan)
FryingPan = cls("FryingPan", Pan, "frying pan", "A shallow pan with a long handle, for frying food in oil.",
                tokens=["frying_pan", "skillet", "frypan"])
sub(FryingPan, some(canHold, Oil))
Wok = cls("Wok", Pan, "wok", "A pan with a convex bottom, for stir-frying in Chinese cooking.", tokens=["wok"])
sub(Wok, some(canHold, Oil))
disjoint(FryingPan, Wok)

Carton = cls("Carton", Box, "carton", "Defined: a box made of paper or cardboard (cereal and pasta boxes are cartons).",
             tokens=["carton"])
equiv(Carton, and_(Box, some(hasMaterial, Paper)))
PlasticBag = cls("PlasticBag", Bag, "plastic bag", "Defined: a bag made of thin plastic (a rice bag is one).",
                 tokens=["plastic_bag"])
equiv(PlasticBag, and_(Bag, some(hasMaterial, ThinPlastic)))
MilkChurn = cls("MilkChurn", Can, "milk churn",
    "A large metal can with a lid, to carry milk (ImageNet's 'milk can'; the dataset's milk_can is "
    "a paper carton, rs:MilkCan).", tokens=["milk_churn"])
sub(MilkChurn, some(canHold, Milk))

KitchenUtensil = cls("KitchenUtensil", PhysicalObject, "kitchen utensil",
    "A hand tool used to prepare or serve food: a spoon, a ladle, a spatula.",
    tokens=["kitchen_utensil", "utensil"])
Spoon = cls("Spoon", KitchenUtensil, "spoon", "A utensil with a small shallow bowl on a handle, to stir, serve or eat.",
            tokens=["spoon"])
WoodenSpoon = cls("WoodenSpoon", Spoon, "wooden spoon", "Defined: a spoon made of wood.", tokens=["wooden_spoon"])
equiv(WoodenSpoon, and_(Spoon, some(hasMaterial, Wood)))
Ladle = cls("Ladle", KitchenUtensil, "ladle",
    "A deep spoon with a long handle, to move soup or another liquid from one container to another; "
    "it holds what it carries, so it is a container too.", tokens=["ladle"])
sub(Ladle, some(canHold, FluidFood))
Spatula = cls("Spatula", KitchenUtensil, "spatula", "A turner with a flat flexible blade, to lift or turn food in a pan.",
              tokens=["spatula", "turner"])
disjoint(Spoon, Ladle, Spatula)
Lid = cls("Lid", PhysicalObject, "lid", "A removable cover for the opening of a pot, pan, jar or box.",
          tokens=["lid", "pot_lid"])
disjoint(Lid, KitchenUtensil, EndEffector)
disjoint(Lid, Container, Manipulator)
disjoint(KitchenUtensil, Manipulator)
disjoint(EndEffector, Container)

# a person can grasp every one of them (the dataset's objects are in GRASPS)
KITCHEN_OBJECTS = (Teapot, Coffeepot, Pitcher, WateringCan, Plate, Bucket, Packet, WaterBottle, PopBottle,
                   WineBottle, BeerBottle, PillBottle, Jug, MeasuringCup, BeerGlass, Goblet, CoffeeMug,
                   MixingBowl, SoupBowl, Caldron, DutchOven, Saucepan, FryingPan, Wok, Carton, PlasticBag,
                   MilkChurn, Spoon, Ladle, Spatula, Lid)
for thing in KITCHEN_OBJECTS:
    sub(thing, some(isGraspableBy, HumanHand))


# --- WordNet 3.0 synsets ------------------------------------------------------------------------------
# skos:exactMatch: the synset means what the class means (at most one per class, one class per synset).
# skos:closeMatch: a different concept that overlaps the class, so that seeing one is evidence for the
# other: a water bottle is usually a plastic bottle; ImageNet's 'cup' is WordNet's drink (a punch) but
# its photographs are cups. IRIs: http://wordnet-rdf.princeton.edu/wn30/<8-digit offset>-n, the offset
# of an ImageNet id (n04557648 -> 04557648-n). docs/ontology.md lists why, and every synset that is not
# an ImageNet-1k class; tests check each offset against captioner/data/imagenet_synsets.txt and that list.

WN30 = Namespace("http://wordnet-rdf.princeton.edu/wn30/")


def synset(offset: str) -> URIRef:
    return WN30[f"{offset}-n"]


SYNSETS = [  # class, exactMatch offset or None, closeMatch offsets
    (Food, "00021265", ()), (Water, "07935504", ()), (Milk, "07844042", ()), (Oil, "07673145", ()),
    (Beverage, None, ("07881800",)), (Rice, "07804323", ()), (Cereal, "07702796", ()),
    (Pasta, "07698915", ()),
    (Container, "03094503", ()), (Cup, "03147509", ("07930864",)), (Mug, "03797390", ()),
    (Bowl, "02881193", ("02880940",)), (Bottle, "02876657", ()), (WaterKettle, "04397768", ("03612814",)),
    (Pot, "03990474", ()), (Pan, "03880531", ()), (Box, "02883344", ()), (Bag, "02773037", ()),
    (Can, None, ("02946921",)),
    (GlassCup, None, ("03438257",)), (PaperCup, "03216710", ()), (CentricMug, None, ("03063599",)),
    (HardBottle, None, ("04557648",)), (PlasticBottle, None, ("04557648", "03983396")),
    (IronPan, None, ("03400231",)), (MilkCan, None, ("02971356",)),
    (Teapot, "04398044", ()), (Coffeepot, "03063689", ()), (Pitcher, "03950228", ()),
    (WateringCan, "04560292", ()), (Plate, "03959485", ("07579787",)), (Bucket, "02909870", ()),
    (Packet, "03871628", ()), (WaterBottle, "04557648", ()), (PopBottle, "03983396", ()),
    (WineBottle, "04591713", ()), (BeerBottle, "02823428", ()), (PillBottle, "03937543", ()),
    (Jug, "03603722", ()), (WaterJug, "04560804", ()), (WhiskeyJug, "04579145", ()),
    (MeasuringCup, "03733805", ()), (BeerGlass, "02823750", ()), (Goblet, "03443371", ()),
    (CoffeeMug, "03063599", ()), (MixingBowl, "03775546", ()), (SoupBowl, "04263257", ()),
    (Caldron, "02939185", ()), (DutchOven, "03259401", ("03259280",)), (Saucepan, "04138977", ()),
    (FryingPan, "03400231", ()), (Wok, "04596742", ()), (Carton, "02971356", ()),
    (PlasticBag, "03958227", ()), (MilkChurn, "03764736", ()),
    (KitchenUtensil, "03621049", ()), (Spoon, "04284002", ()), (WoodenSpoon, "04597913", ()),
    (Ladle, "03633091", ()), (Spatula, "04270147", ()), (Lid, "03661340", ()),
    (HumanHand, "05564590", ()), (RobotArm, None, ("02761392",)),
]
for term, exact, close in SYNSETS:
    if exact:
        g.add((term, SKOS.exactMatch, synset(exact)))
    for offset in close:
        g.add((term, SKOS.closeMatch, synset(offset)))


# --- individuals: the objects and manipulators of the RS-RGBD scenes -------------------------------

INVENTORY = [
    (CentricBowl, 2, "ceramic bowl"), (CentricMug, 4, "ceramic mug"), (CerealBox, 2, "cereal box"),
    (GlassCup, 2, "glass cup"), (GlassMug, 1, "glass mug"), (GlassWaterKettle, 1, "glass water kettle"),
    (HardBottle, 1, "hard bottle"), (HardWaterKettle, 1, "hard water kettle"), (IronPot, 1, "iron pot"),
    (IronPan, 1, "iron pan"), (OilBottle, 2, "oil bottle"), (PlasticBottle, 4, "plastic bottle"),
    (RiceBag, 1, "rice bag"), (PaperCup, 1, "paper cup"), (PlasticCup, 1, "plastic cup"),
    (BlenderCup, 1, "blender cup"), (MilkCan, 1, "milk carton"), (PastaBox, 1, "pasta box"),
]
for klass, count, phrase in INVENTORY:
    local = klass.split("#")[-1]
    for i in range(1, count + 1):
        individual(local[0].lower() + local[1:] + str(i), klass, f"{phrase} {i}",
                   f"{phrase.capitalize()} number {i} seen in the RS-RGBD videos.")
wam1 = individual("wam1", WAMArm, "WAM arm 1", "The Barrett WAM arm of the RS-RGBD robot videos.")
kinova1 = individual("kinova1", KinovaArm, "Kinova arm 1", "A Kinova arm, the third manipulator the paper's ontology knows.")
hand1 = individual("humanHand1", HumanHand, "human hand 1", "The hand of a person in the RS-RGBD human videos.")
g.add((wam1, canGrasp, RS.glassCup1))
g.add((kinova1, canGrasp, RS.plasticBottle1))
g.add((hand1, canGrasp, RS.riceBag1))


# --- write ----------------------------------------------------------------------------------------

def rs_terms() -> list[str]:
    return sorted({str(s)[len(str(RS)):] for s in g.subjects() if isinstance(s, URIRef) and str(s).startswith(str(RS))})


NAMESPACE_TEMPLATE = '''"""rdflib DefinedNamespace of every term of the robot_semantics ontology (rs:), generated from the OWL file.

    from rsk.kb.ontology.terms import RS; RS.ColdWater   # an unknown name raises AttributeError

Regenerate with `.venv/bin/python tools/build_ontology.py`; tests/kb/ontology/test_ontology_content.py checks
that this list and ontology/robot_semantics.owl name the same terms.
"""
from __future__ import annotations

from rdflib.namespace import DefinedNamespace, Namespace
from rdflib.term import URIRef


class RS(DefinedNamespace):
    """https://w3id.org/rsk/onto# : classes, properties and individuals of the Robot Semantics ontology."""

    _NS = Namespace("{ns}")
    _fail = True

{terms}
'''


# --- the SOMA / DUL bridge ------------------------------------------------------------------------

BRIDGE_FILE = ROOT / "ontology" / "bridges" / "soma.owl"
SOMA = Namespace("http://www.ease-crc.org/ont/SOMA.owl#")
DUL = Namespace("http://www.ontologydesignpatterns.org/ont/dul/DUL.owl#")


def build_bridge() -> Graph:
    """Our terms placed under SOMA/DUL by IRI; the foreign terms are declared here, never imported."""
    b = Graph()
    for prefix, ns in (("rs", RS), ("soma", SOMA), ("dul", DUL), ("owl", OWL), ("rdfs", RDFS),
                       ("dcterms", DCTERMS)):
        b.bind(prefix, ns)
    onto = URIRef(IRI + "/bridges/soma")
    b.add((onto, RDF.type, OWL.Ontology))
    b.add((onto, OWL.versionIRI, URIRef(f"{IRI}/bridges/soma/{VERSION}")))
    b.add((onto, DCTERMS.title, Literal("Robot Semantics to SOMA/DUL bridge", lang="en")))
    b.add((onto, RDFS.label, Literal("Robot Semantics to SOMA/DUL bridge", lang="en")))
    b.add((onto, DCTERMS.description, Literal(
        "Places the actions, objects and manipulators of the Robot Semantics ontology under the "
        "SOMA and DOLCE+DnS Ultralite (DUL) terms of the same meaning, by IRI. The SOMA and DUL terms "
        "used are declared here with the few of their axioms the mapping relies on, so the bridge "
        "works offline without owl:imports; reason over it together with robot_semantics.owl.",
        lang="en")))
    b.add((onto, RDFS.comment, Literal(
        "SOMA models grasping, pouring and so on as tasks (dul:Task) that an action executes, so "
        "rs:Grasping is mapped to a dul:Action that executes the task soma:Grasping, not to the task itself.",
        lang="en")))
    b.add((onto, DCTERMS.license, URIRef("https://www.apache.org/licenses/LICENSE-2.0")))
    for ap in (DCTERMS.title, DCTERMS.description, DCTERMS.license):
        b.add((ap, RDF.type, OWL.AnnotationProperty))

    def foreign(term, kind, label, comment, parents=()):
        b.add((term, RDF.type, kind))
        source = "SOMA" if term.startswith(str(SOMA)) else "DUL"
        # tagged with their source, so that they never clash with the rs: term they are mapped to
        b.add((term, RDFS.label, Literal(f"{label} ({source})", lang="en")))
        b.add((term, RDFS.comment, Literal(comment, lang="en")))
        for parent in parents:
            b.add((term, RDFS.subPropertyOf if kind == OWL.ObjectProperty else RDFS.subClassOf, parent))

    foreign(DUL.Entity, OWL.Class, "entity", "DUL: anything, real or imagined.")
    foreign(DUL.Object, OWL.Class, "object", "DUL: an entity wholly present at any time it is present.", [DUL.Entity])
    foreign(DUL.Event, OWL.Class, "event", "DUL: an entity that happens and unfolds in time.", [DUL.Entity])
    b.add((DUL.Object, OWL.disjointWith, DUL.Event))
    foreign(DUL.Action, OWL.Class, "action", "DUL: an event executed by an agent with a plan.", [DUL.Event])
    foreign(DUL.PhysicalObject, OWL.Class, "physical object", "DUL: an object with a proper space region.", [DUL.Object])
    foreign(DUL.PhysicalBody, OWL.Class, "physical body", "DUL: a physical object studied by natural science.", [DUL.PhysicalObject])
    foreign(DUL.Substance, OWL.Class, "substance", "DUL: a physical body without designed boundaries.", [DUL.PhysicalBody])
    foreign(DUL.Concept, OWL.Class, "concept", "DUL: a social object that classifies entities.", [DUL.Object])
    foreign(DUL.Task, OWL.Class, "task", "DUL: a concept that classifies actions.", [DUL.Concept])
    foreign(DUL.Region, OWL.Class, "region", "DUL: a space in which qualities of entities are located.", [DUL.Entity])
    foreign(DUL.InformationObject, OWL.Class, "information object", "DUL: a piece of information, such as a recording.", [DUL.Object])
    foreign(DUL.hasParticipant, OWL.ObjectProperty, "has participant", "DUL: an object taking part in an event.")
    b.add((DUL.hasParticipant, RDFS.domain, DUL.Event))
    b.add((DUL.hasParticipant, RDFS.range, DUL.Object))
    foreign(DUL.executesTask, OWL.ObjectProperty, "executes task", "DUL: the task an action executes.")
    b.add((DUL.executesTask, RDFS.domain, DUL.Action))
    b.add((DUL.executesTask, RDFS.range, DUL.Task))
    foreign(SOMA.PhysicalAction, OWL.Class, "physical action", "SOMA: an action that moves the agent's body.", [DUL.Action])
    foreign(SOMA.PhysicalTask, OWL.Class, "physical task", "SOMA: a task executed by a physical action.", [DUL.Task])
    foreign(SOMA.Manipulating, OWL.Class, "manipulating", "SOMA: a physical task acting on an object.", [SOMA.PhysicalTask])
    for name, label in (("Grasping", "grasping"), ("Releasing", "releasing"), ("Holding", "holding"),
                        ("Pouring", "pouring")):
        foreign(SOMA[name], OWL.Class, label, f"SOMA: the task of {label}.", [SOMA.Manipulating])
    foreign(SOMA.PrehensileEffector, OWL.Class, "prehensile effector",
            "SOMA: a part of an agent's body used for grasping.", [DUL.PhysicalObject])
    foreign(SOMA.Hand, OWL.Class, "hand", "SOMA: a prehensile effector with palm, fingers and thumb.",
            [SOMA.PrehensileEffector])
    foreign(SOMA.DesignedContainer, OWL.Class, "designed container",
            "SOMA: an artifact designed to contain things.", [DUL.PhysicalObject])
    for name in ("Cup", "Bowl", "Bottle"):
        foreign(SOMA[name], OWL.Class, name.lower(), f"SOMA: a {name.lower()}.", [SOMA.DesignedContainer])
    foreign(SOMA.Fluid, OWL.Class, "fluid", "SOMA: a substance that flows.", [DUL.Substance])

    mapping = [
        (RS.Event, DUL.Event), (RS.Action, SOMA.PhysicalAction), (RS.PhysicalThing, DUL.PhysicalObject),
        (RS.Substance, DUL.Substance), (RS.FluidFood, SOMA.Fluid), (RS.Container, SOMA.DesignedContainer),
        (RS.Cup, SOMA.Cup), (RS.Bowl, SOMA.Bowl), (RS.Bottle, SOMA.Bottle),
        (RS.Manipulator, SOMA.PrehensileEffector), (RS.HumanHand, SOMA.Hand), (RS.ValuePartition, DUL.Region),
        (RS.Clip, DUL.InformationObject),
    ]
    for ours, theirs in mapping:
        b.add((ours, RDF.type, OWL.Class))
        b.add((ours, RDFS.subClassOf, theirs))
    for ours, task in ((RS.Grasping, SOMA.Grasping), (RS.Releasing, SOMA.Releasing),
                       (RS.Holding, SOMA.Holding), (RS.Pouring, SOMA.Pouring)):
        restriction = BNode()
        b.add((ours, RDF.type, OWL.Class))
        b.add((restriction, RDF.type, OWL.Restriction))
        b.add((restriction, OWL.onProperty, DUL.executesTask))
        b.add((restriction, OWL.someValuesFrom, task))
        b.add((ours, RDFS.subClassOf, restriction))
    # the task model (issue 19): tasks execute SOMA's tasks, steps are DUL constituents in DUL's order
    foreign(SOMA.Transporting, OWL.Class, "transporting", "SOMA: the task of moving an object elsewhere.",
            [SOMA.Manipulating])
    foreign(DUL.hasConstituent, OWL.ObjectProperty, "has constituent",
            "DUL: a part of an entity at a finer level of granularity, such as a step of an action.")
    foreign(DUL.directlyPrecedes, OWL.ObjectProperty, "directly precedes",
            "DUL: an event happens right before another, with nothing in between.")
    for ours, task in ((RS.PouringTask, SOMA.Pouring), (RS.TransportTask, SOMA.Transporting)):
        restriction = BNode()
        b.add((ours, RDF.type, OWL.Class))
        b.add((restriction, RDF.type, OWL.Restriction))
        b.add((restriction, OWL.onProperty, DUL.executesTask))
        b.add((restriction, OWL.someValuesFrom, task))
        b.add((ours, RDFS.subClassOf, restriction))
    for prop in (DUL.hasConstituent, DUL.directlyPrecedes):
        b.add((prop, RDFS.domain, DUL.Entity))
        b.add((prop, RDFS.range, DUL.Entity))
    for ours, theirs, domain, range_ in ((RS.hasStep, DUL.hasConstituent, RS.Action, RS.Action),
                                         (RS.directlyFollowedBy, DUL.directlyPrecedes, RS.Event, RS.Event)):
        b.add((ours, RDF.type, OWL.ObjectProperty))
        b.add((ours, RDFS.subPropertyOf, theirs))
        b.add((ours, RDFS.domain, domain))
        b.add((ours, RDFS.range, range_))
    b.add((RS.Step, RDF.type, OWL.Class))
    b.add((RS.Step, RDFS.subClassOf, DUL.InformationObject))
    b.add((RS.hasParticipant, RDF.type, OWL.ObjectProperty))
    b.add((RS.hasParticipant, RDFS.subPropertyOf, DUL.hasParticipant))
    b.add((RS.hasParticipant, RDFS.domain, RS.Event))
    union, members = BNode(), BNode()
    Collection(b, members, [RS.PhysicalThing, RS.Empty])
    b.add((union, RDF.type, OWL.Class))
    b.add((union, OWL.unionOf, members))
    b.add((RS.hasParticipant, RDFS.range, union))
    b.add((RS.Empty, RDF.type, OWL.Class))
    # our terms keep their own labels and comments here, so the bridge reads (and lints) on its own
    for term in {s for s in b.subjects() if isinstance(s, URIRef) and s.startswith(str(RS))}:
        for p in (RDFS.label, RDFS.comment):
            for o in g.objects(term, p):
                b.add((term, p, o))
    return b


# --- a stable, readable RDF/XML writer -----------------------------------------------------------
# rdflib's "xml" writer is flat (rdf:Description + rdf:nodeID) and its order changes from run to run;
# "pretty-xml" drops list members. This one writes what Protégé writes: one typed element per entity
# in a fixed order, restrictions and class expressions nested, lists as rdf:parseType="Collection".

ENTITY_ORDER = [OWL.Ontology, OWL.AnnotationProperty, OWL.ObjectProperty, OWL.DatatypeProperty,
                OWL.Class, OWL.NamedIndividual]
PREDICATE_ORDER = [RDF.type, RDFS.label, SKOS.altLabel, RDFS.comment]


def write_rdfxml(graph: Graph) -> bytes:
    from xml.sax.saxutils import escape, quoteattr

    namespaces = sorted(((p, str(n)) for p, n in graph.namespaces() if p and p != "xml"), key=lambda x: x[0])
    used: set[str] = set()

    def qname(term: URIRef) -> str:
        best = max((ns for _, ns in namespaces if term.startswith(ns)), key=len, default=None)
        prefix = next(p for p, ns in namespaces if ns == best) if best else None
        local = term[len(best):] if best else ""
        if not prefix or not re.fullmatch(r"[A-Za-z_][\w.-]*", local):
            raise ValueError(f"no XML name for {term}")
        used.add(prefix)
        return f"{prefix}:{local}"

    def node(subject, indent: str, element: str | None = None) -> list[str]:
        types = sorted(graph.objects(subject, RDF.type), key=str)
        main = next((t for t in [*ENTITY_ORDER, OWL.Restriction, OWL.AllDisjointClasses, RDFS.Datatype]
                     if t in types), None)
        tag = element or (qname(main) if main is not None else "rdf:Description")
        attr = f" rdf:about={quoteattr(str(subject))}" if isinstance(subject, URIRef) else ""
        body = []
        pairs = sorted(((p, o) for p, o in graph.predicate_objects(subject) if not (p == RDF.type and o == main)),
                       key=lambda po: (PREDICATE_ORDER.index(po[0]) if po[0] in PREDICATE_ORDER else 9,
                                       qname(po[0]), sort_key(po[1])))
        for p, o in pairs:
            body += prop(p, o, indent + "  ")
        if not body:
            return [f"{indent}<{tag}{attr}/>"]
        return [f"{indent}<{tag}{attr}>", *body, f"{indent}</{tag}>"]

    def prop(p: URIRef, o, indent: str) -> list[str]:
        tag = qname(p)
        if isinstance(o, Literal):
            lang = f" xml:lang={quoteattr(o.language)}" if o.language else ""
            dtype = f" rdf:datatype={quoteattr(str(o.datatype))}" if o.datatype else ""
            return [f"{indent}<{tag}{lang}{dtype}>{escape(str(o))}</{tag}>"]
        if isinstance(o, URIRef):
            return [f"{indent}<{tag} rdf:resource={quoteattr(str(o))}/>"]
        if graph.value(o, RDF.first) is not None or o == RDF.nil:
            lines = [f'{indent}<{tag} rdf:parseType="Collection">']
            for member in graph.items(o):
                lines += ([f"{indent}  <rdf:Description rdf:about={quoteattr(str(member))}/>"]
                          if isinstance(member, URIRef) else node(member, indent + "  "))
            return lines + [f"{indent}</{tag}>"]
        return [f"{indent}<{tag}>", *node(o, indent + "  "), f"{indent}</{tag}>"]

    def sort_key(o) -> str:
        return "\n".join(node(o, "")) if isinstance(o, BNode) else str(o)

    def rank(subject) -> tuple:
        types = set(graph.objects(subject, RDF.type))
        kind = next((i for i, t in enumerate(ENTITY_ORDER) if t in types), len(ENTITY_ORDER))
        return kind, str(subject)

    named = sorted({s for s in graph.subjects() if isinstance(s, URIRef)}, key=rank)
    roots = sorted((s for s in set(graph.subjects()) if isinstance(s, BNode) and (None, None, s) not in graph),
                   key=sort_key)
    body: list[str] = []
    for subject in [*named, *roots]:
        body += [""] + node(subject, "  ")
    lines = ['<?xml version="1.0" encoding="utf-8"?>', "<rdf:RDF"]
    lines += [f"    xmlns:{p}={quoteattr(ns)}" for p, ns in namespaces if p in used | {"rdf"}]
    lines[-1] += ">"
    lines += body + ["", "</rdf:RDF>", ""]
    return "\n".join(lines).encode("utf-8")


def main() -> int:
    OWL_FILE.write_bytes(write_rdfxml(g))
    BRIDGE_FILE.write_bytes(write_rdfxml(build_bridge()))
    terms = "\n".join(f"    {t}: URIRef" for t in rs_terms())
    NAMESPACE_FILE.write_text(NAMESPACE_TEMPLATE.format(ns=str(RS), terms=terms))
    print(f"wrote {OWL_FILE.relative_to(ROOT)} ({len(g)} triples) and {NAMESPACE_FILE.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
