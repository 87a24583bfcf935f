"""Hand-written graphs in the contract's dynamic-graph model, for the SHACL tests.

    data = trig(clip(0, "grasping", "wam", "glass_cup"), clip(1, "pouring", "wam", "cold_water", "glass_cup", "centric_bowl"))

TBOX is a small ontology with the contract's names (taxonomy, canGrasp, materials and
temperatures, graspers, the roles each action needs), so these tests do not depend on the bundled
ontology as it evolves. The graphs carry no clip state: `validate` derives it from the events, as
it does for any graph written before the state existed.
"""
from __future__ import annotations

PREFIXES = """\
@prefix rs:   <https://w3id.org/rsk/onto#> .
@prefix rdf:  <http://www.w3.org/1999/02/22-rdf-syntax-ns#> .
@prefix rdfs: <http://www.w3.org/2000/01/rdf-schema#> .
@prefix owl:  <http://www.w3.org/2002/07/owl#> .
@prefix xsd:  <http://www.w3.org/2001/XMLSchema#> .
@prefix time: <http://www.w3.org/2006/time#> .
@prefix prov: <http://www.w3.org/ns/prov#> .
@prefix run:  <urn:rsk:run:t/> .
"""

TBOX = PREFIXES + """
rs:Event a owl:Class . rs:Action a owl:Class ; rdfs:subClassOf rs:Event .
rs:Grasping a owl:Class ; rdfs:subClassOf rs:Action .  rs:Releasing a owl:Class ; rdfs:subClassOf rs:Action .
rs:Pouring a owl:Class ; rdfs:subClassOf rs:Action .   rs:Holding a owl:Class ; rdfs:subClassOf rs:Action .
rs:Moving a owl:Class ; rdfs:subClassOf rs:Action .    rs:NoAction a owl:Class ; rdfs:subClassOf rs:Action .
rs:Clip a owl:Class . rs:Run a owl:Class .
rs:PhysicalThing a owl:Class .
rs:Manipulator a owl:Class ; rdfs:subClassOf rs:PhysicalThing .
rs:PhysicalObject a owl:Class ; rdfs:subClassOf rs:PhysicalThing .
rs:Substance a owl:Class ; rdfs:subClassOf rs:PhysicalThing .
rs:Container a owl:Class ; rdfs:subClassOf rs:PhysicalObject .
rs:Cup a owl:Class ; rdfs:subClassOf rs:Container .  rs:Bowl a owl:Class ; rdfs:subClassOf rs:Container .
rs:Bottle a owl:Class ; rdfs:subClassOf rs:Container .
rs:Food a owl:Class ; rdfs:subClassOf rs:Substance .
rs:FluidFood a owl:Class ; rdfs:subClassOf rs:Food .  rs:GranularFood a owl:Class ; rdfs:subClassOf rs:Food .
rs:Water a owl:Class ; rdfs:subClassOf rs:FluidFood .  rs:Rice a owl:Class ; rdfs:subClassOf rs:GranularFood .
rs:TemperatureValuePartition a owl:Class .
rs:Cold a owl:Class ; rdfs:subClassOf rs:TemperatureValuePartition .
rs:Hot a owl:Class ; rdfs:subClassOf rs:TemperatureValuePartition .
rs:BurningHot a owl:Class ; rdfs:subClassOf rs:TemperatureValuePartition .
rs:MaterialPartition a owl:Class .
rs:Glass a owl:Class ; rdfs:subClassOf rs:MaterialPartition ,
    [ owl:onProperty rs:canWithstandTemperature ; owl:someValuesFrom rs:Cold ] ,
    [ owl:onProperty rs:canWithstandTemperature ; owl:someValuesFrom rs:Hot ] ,
    [ owl:onProperty rs:canWithstandTemperature ; owl:someValuesFrom rs:BurningHot ] .
rs:Paper a owl:Class ; rdfs:subClassOf rs:MaterialPartition ,
    [ owl:onProperty rs:canWithstandTemperature ; owl:someValuesFrom rs:Cold ] ,
    [ owl:onProperty rs:canWithstandTemperature ; owl:someValuesFrom rs:Hot ] .
rs:ColdWater a owl:Class ; owl:equivalentClass [ owl:intersectionOf ( rs:Water
    [ a owl:Restriction ; owl:onProperty rs:hasTemperature ; owl:someValuesFrom rs:Cold ] ) ] .
rs:BurningHotWater a owl:Class ; owl:equivalentClass [ owl:intersectionOf ( rs:Water
    [ a owl:Restriction ; owl:onProperty rs:hasTemperature ; owl:someValuesFrom rs:BurningHot ] ) ] .
rs:GlassCup a owl:Class ; owl:equivalentClass [ owl:intersectionOf ( rs:Cup
    [ a owl:Restriction ; owl:onProperty rs:hasMaterial ; owl:someValuesFrom rs:Glass ] ) ] .
rs:PaperCup a owl:Class ; owl:equivalentClass [ owl:intersectionOf ( rs:Cup
    [ a owl:Restriction ; owl:onProperty rs:hasMaterial ; owl:someValuesFrom rs:Paper ] ) ] .
rs:CentricBowl a owl:Class ; rdfs:subClassOf rs:Bowl .
rs:PlasticBottle a owl:Class ; rdfs:subClassOf rs:Bottle .
rs:RiceBag a owl:Class ; rdfs:subClassOf rs:Container .
rs:Manipulator rdfs:subClassOf [ owl:onProperty rs:canGrasp ; owl:someValuesFrom rs:PhysicalObject ] .
rs:HumanHand a owl:Class ; rdfs:subClassOf rs:Manipulator .
rs:WAMArm a owl:Class ; rdfs:subClassOf rs:Manipulator .
rs:Cup rdfs:subClassOf [ owl:onProperty rs:isGraspableBy ; owl:someValuesFrom rs:HumanHand ] ,
    [ owl:onProperty rs:isGraspableBy ; owl:someValuesFrom rs:WAMArm ] .
rs:Bottle rdfs:subClassOf [ owl:onProperty rs:isGraspableBy ; owl:someValuesFrom rs:Manipulator ] .
rs:CentricBowl rdfs:subClassOf [ owl:onProperty rs:isGraspableBy ; owl:someValuesFrom rs:HumanHand ] .
rs:hasAgent rdfs:subPropertyOf rs:hasParticipant .  rs:hasPatient rdfs:subPropertyOf rs:hasParticipant .
rs:hasSource rdfs:subPropertyOf rs:hasParticipant .  rs:hasDestination rdfs:subPropertyOf rs:hasParticipant .
rs:Pourable a owl:Class ; owl:equivalentClass [ a owl:Class ; owl:unionOf ( rs:FluidFood rs:GranularFood ) ] .
rs:Grasping rdfs:subClassOf [ owl:onProperty rs:hasAgent ; owl:someValuesFrom rs:Manipulator ] .
rs:Releasing rdfs:subClassOf [ owl:onProperty rs:hasAgent ; owl:someValuesFrom rs:Manipulator ] .
rs:Holding rdfs:subClassOf [ owl:onProperty rs:hasAgent ; owl:someValuesFrom rs:Manipulator ] .
rs:Moving rdfs:subClassOf [ owl:onProperty rs:hasAgent ; owl:someValuesFrom rs:Manipulator ] .
rs:Pouring rdfs:subClassOf [ owl:onProperty rs:hasAgent ; owl:someValuesFrom rs:Manipulator ] ,
    [ owl:onProperty rs:hasPatient ; owl:someValuesFrom rs:Pourable ] ,
    [ owl:onProperty rs:hasSource ; owl:someValuesFrom rs:Container ] ,
    [ owl:onProperty rs:hasDestination ; owl:someValuesFrom rs:Container ] .
"""

CLASSES = {
    "wam": "WAMArm", "human": "HumanHand", "glass_cup": "GlassCup", "paper_cup": "PaperCup",
    "centric_bowl": "CentricBowl", "plastic_bottle": "PlasticBottle", "rice_bag": "RiceBag",
    "cold_water": "ColdWater", "burning_hot_water": "BurningHotWater", "rice": "Rice",
}
ACTIONS = {"grasping": "Grasping", "releasing": "Releasing", "pouring": "Pouring",
           "holding": "Holding", "moving": "Moving"}


def clip(k: int, action: str, agent: str | None, patient: str | None = None, source: str | None = None,
         destination: str | None = None, *, start: float | None = None, end: float | None = None,
         confidence: float = 0.9, metadata: str = "") -> str:
    """TriG for clip k: its named graph (event, binary edges, types) and its default-graph metadata."""
    start = 0.5 * k if start is None else start
    end = start + 1.0 if end is None else end
    ev = f"<urn:rsk:run:t/clip/{k}/event>"
    c = f"<urn:rsk:run:t/clip/{k}>"
    lines = [f"{ev} a rs:{ACTIONS[action]} ; rs:observedIn {c} ."]
    roles = (("hasAgent", agent), ("hasPatient", patient), ("hasSource", source),
             ("hasDestination", destination))
    for prop, token in roles:
        if token:
            lines.append(f"{ev} rs:{prop} <urn:rsk:run:t/entity/{token}> .")
            lines.append(f"<urn:rsk:run:t/entity/{token}> a rs:{CLASSES.get(token, token)} ; rdfs:label \"{token}\" .")
    if agent and patient:
        verb = {"grasping": "grasps", "releasing": "releases", "pouring": "pours",
                "holding": "holds", "moving": "moves"}[action]
        lines.append(f"<urn:rsk:run:t/entity/{agent}> rs:{verb} <urn:rsk:run:t/entity/{patient}> .")
    if action == "pouring" and patient and source:
        lines.append(f"<urn:rsk:run:t/entity/{patient}> rs:pouredFrom <urn:rsk:run:t/entity/{source}> .")
    if action == "pouring" and patient and destination:
        lines.append(f"<urn:rsk:run:t/entity/{patient}> rs:pouredInto <urn:rsk:run:t/entity/{destination}> .")
    named = f"{c} {{\n  " + "\n  ".join(lines) + "\n}\n"
    meta = metadata or (
        f"{c} a rs:Clip ; rs:clipIndex {k} ; rs:inRun run:run ; rs:startFrame {int(start * 30)} ;"
        f" rs:endFrame {int(end * 30) - 1} ; rs:startSeconds \"{start}\"^^xsd:double ;"
        f" rs:endSeconds \"{end}\"^^xsd:double ; rs:fps \"30.0\"^^xsd:double ;"
        f" rs:confidence \"{confidence}\"^^xsd:double ; prov:wasGeneratedBy run:run ;"
        f" time:hasBeginning <urn:rsk:run:t/clip/{k}/begin> ; time:hasEnd <urn:rsk:run:t/clip/{k}/end> .\n"
    )
    return named + meta


def trig(*clips: str) -> str:
    return PREFIXES + "run:run a rs:Run, prov:Activity .\n" + "".join(clips)
