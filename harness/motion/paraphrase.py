"""A paraphrase grammar for the procedural library's captions, applied at training time.

The library captions every clip from a few templates per family
(``harness.motion.procedural.families``), so a model trained on them meets few words. This
module rewrites a caption into other words with the same meaning; the library, its captions
and its data hash stay as they are (this file is outside ``procedural/``, whose sources the
library's hash covers). ``paraphrase(caption, family, index)`` is deterministic: one caption,
family and index give one paraphrase, in every process.

A paraphrase is made in four steps, each a choice drawn from a generator seeded by (the
caption with its side words blanked, index), so that the mirror of a caption is paraphrased
into the mirror of its paraphrase:

1. **Phrases**: the rules of ``SHARED`` and of the family's entry in ``FAMILY_RULES``, in that
   order of specificity (the family's first), each a regular expression and the phrases it may
   become. Every option of a rule means what its pattern means; a rule never writes a side word
   (left, right, clockwise... : ``harness.motion.captions``' mirror words), a count or a speed
   word that its match did not hold (``{0}`` copies the matched side word). A phrase once
   rewritten is not rewritten again by a later rule.
2. **Subject**: the subject the template put at the start of the sentence (or after its leading
   clause) becomes one of ``SUBJECTS``; a gendered one turns ``their`` into his / her.
3. **Sentence form**: one of ``FORMS`` (``S walks`` / ``S is walking`` / ``we see S walking``
   / ``the video shows S walking`` / ``here, S walks``). The forms with a gerund need the verb
   after the subject in ``GERUND``; else the caption keeps the plain form.
4. **Case**: a capital first letter three times in ten, as the library's captions.

Speed words keep their class (slow, normal, fast: a speed rule's options are all of the
class of its pattern, and only a caption that states a speed has one), counts their number (``once`` /
``one time``, ``twice`` / ``two times``), sides their side, clause order its order
(``tests/test_paraphrase.py`` checks all of it on every template of every family). Nothing of
``results/generate/heldout_phrasings.toml`` was used to write it.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass

import numpy as np

from harness.motion.captions import _WORD as SIDE_WORD


@dataclass(frozen=True)
class Rule:
    """``pattern`` (a regular expression, case-insensitive, whole words) and what a match may
    become; ``{0}``, ``{1}`` in an option are the pattern's groups (a side word, a number, a
    word kept as it was)."""

    pattern: str
    options: tuple[str, ...]

    def __post_init__(self):
        for o in self.options:
            # a side word written by an option would be a side the caption did not say
            if SIDE_WORD.search(re.sub(r"\{\d\}", "", o)):
                raise ValueError(
                    f"harness/motion/paraphrase.py: rule {self.pattern!r} writes a side word in {o!r}"
                )


def R(pattern: str, *options: str) -> Rule:
    return Rule(pattern, tuple(options))


_SIDE = r"(left|right)"

SHARED: tuple[Rule, ...] = (
    # speed (only where the caption states one; the class is kept)
    R(r", moving slowly\b", ", moving slowly", ", taking it slowly", ", without hurrying"),
    R(r", moving fast\b", ", moving fast", ", moving quickly"),
    R(r"\bin a slow and controlled way\b", "in a slow and controlled way", "slowly and with control", "unhurriedly"),
    R(r"\b(?:slowly|at a slow pace|leisurely)\b", "slowly", "at a slow pace", "leisurely", "unhurriedly",
      "at an unhurried pace"),
    R(r"\b(?:quickly|rapidly|briskly|at a brisk pace|at a fast pace)\b", "quickly", "rapidly", "swiftly",
      "briskly", "at a brisk pace", "at a fast pace", "speedily"),
    R(r"\bat a normal pace\b", "at a normal pace", "at an ordinary pace", "at a regular pace"),
    R(r"\bsteadily\b", "steadily", "at a steady pace"),
    # counts (the number is kept)
    R(r"\btwice\b", "twice", "two times"),
    R(r"\btwo times\b", "two times", "twice"),
    R(r"\bonce\b", "once", "one time"),
    R(r"\bseveral times\b", "several times", "a number of times", "repeatedly"),
    # places and heights
    R(r"\bin place\b", "in place", "on the spot", "in the same spot"),
    R(r"\bon the spot\b", "on the spot", "in place", "in the same spot"),
    R(r"\b(?:above the head|over the head|above their head|overhead)\b", "above the head", "over the head",
      "overhead", "above their head"),
    R(r"\bup high\b", "up high", "high up"),
    # order words (the order of the clauses never changes)
    R(r" and then\b", " and then", ", then", " and after that", " and next"),
    # sides: the side word is copied, never written
    R(r"\bto the " + _SIDE + r"\b", "to the {0}", "to the {0} side", "toward the {0}", "to their {0}"),
    R(r"\bwaving " + _SIDE + r"-handed\b", "waving {0}-handed", "waving the {0} hand", "waving with the {0} hand"),
    R(r"\ba " + _SIDE + r"-handed wave\b", "a {0}-handed wave", "a wave of the {0} hand", "a wave with the {0} hand"),
)  # fmt: skip

_WALK = (
    R(r"\bwalks up\b", "walks up", "approaches", "comes up"),
    R(r"\bwalks away\b", "walks away", "walks off", "heads off on foot"),
    R(r"\bwalks\b", "walks", "steps", "paces"),
    R(r"\bstrolls\b", "strolls", "walks"),
    R(r"\bin a straight line\b", "in a straight line", "along a straight line", "on a straight path"),
    R(r"\bcovers a short distance\b", "covers a short distance", "travels a short way", "goes a short way"),
    R(r"\band stops\b", "and stops", "and comes to a stop", "and halts"),
    R(r"\bmoves forward\b", "moves forward", "heads forward", "advances", "travels forward"),
)
_AHEAD = (
    R(r"\bstraight ahead\b", "straight ahead", "straight forward", "directly ahead", "straight on"),
    R(r"\bforwards?\b(?! jump)", "forward", "forwards", "ahead", "straight on"),
    R(r"\bahead\b", "ahead", "forward", "to the front"),
)
_WAVE = (
    R(r"\bwaves hello\b", "waves hello", "waves a hello", "waves in greeting"),
    R(r"\bwaves goodbye\b", "waves goodbye", "waves farewell", "waves bye"),
    R(r"\bgreets someone\b", "greets someone", "says hello to someone", "greets somebody"),
    R(r"\b(raises|lifts) (the|their)\b", "raises {1}", "lifts {1}", "puts up {1}"),
    R(r"\bto shoulder height\b", "to shoulder height", "up to the shoulder", "to the height of the shoulder"),
)
_HAND_ARM = (
    R(r"\b" + _SIDE + r" (?:hand|arm)\b", "{0} hand", "{0} arm"),
)  # fmt: skip
_LEG_FOOT = (
    R(r"\b" + _SIDE + r" (?:leg|foot)\b", "{0} leg", "{0} foot"),
)  # fmt: skip
_BOTH_ARMS = (R(r"\bboth (?:arms|hands)\b", "both arms", "both hands", "two arms"),)
_JUMP = (
    R(r"\bjumps straight up\b", "jumps straight up", "jumps vertically", "springs straight up"),
    R(r"\bjumps\b", "jumps", "leaps", "springs"),
    R(r"\bleaps\b", "leaps", "jumps", "springs"),
    R(r"\bwith both feet\b", "with both feet", "with feet together", "with both legs"),
    R(r"\bbends (?:their|the) knees\b", "bends their knees", "bends the knees", "flexes the knees"),
)
_TURN = (
    R(r"\bturns around\b", "turns around", "turns all the way round", "turns to face backward"),
    R(r"\bfaces the other way\b", "faces the other way", "ends up facing the opposite way",
      "faces the opposite direction"),
    R(r"\bpivots\b", "pivots", "swivels", "turns"),
    R(r"\brotates\b", "rotates", "turns", "swivels"),
    R(r"\ba quarter turn\b", "a quarter turn", "a quarter of a turn"),
    R(r"\bhalf a turn\b", "half a turn", "a half turn"),
)  # fmt: skip
_SQUAT = (
    R(r"\bsquats down\b", "squats down", "crouches down", "drops into a squat"),
    R(r"\bsquats\b(?! with)", "squats", "crouches"),
    R(r"\bcrouches\b", "crouches", "squats"),
)
_LIFT_ARM = (
    R(r"\braises\b", "raises", "lifts"),
    R(r"\blifts\b", "lifts", "raises"),
    R(r"\bin front of (?:them|the body)\b", "in front of them", "in front of the body", "out in front"),
    R(r"\bout to the sides?\b", "out to the side", "out sideways"),
    R(r"\bstraight up\b", "straight up", "straight upward", "up vertically"),
    R(r"\bup in the air\b", "up in the air", "up high", "into the air"),
    R(r"\bout horizontally\b", "out horizontally", "out level", "out flat"),
    R(r"\bupward\b", "upward", "upwards"),
)

FAMILY_RULES: dict[str, tuple[Rule, ...]] = {
    "walk_forward": (*_WALK, *_AHEAD),
    "walk_backward": (
        R(r"\bsteps back\b", "steps back", "steps backward", "takes steps back"),
        R(r"\bretreats\b", "retreats", "backs away", "backs off"),
        R(r"\bwhile facing forward\b", "while facing forward", "still facing forward", "while facing the front",
          "without turning around"),
        R(r"\bwalks\b", "walks", "steps", "moves"),
        R(r"\bmoves\b", "moves", "goes"),
        R(r"\bbackwards?\b", "backward", "backwards", "in reverse"),
    ),
    "walk_turn": (
        R(r"\bturns " + _SIDE + r"\b", "turns {0}", "bears {0}", "heads {0}"),
        R(r"\bcurves " + _SIDE + r"\b", "curves {0}", "bends {0}", "arcs {0}"),
        R(r"\bheads " + _SIDE + r"\b", "heads {0}", "goes {0}", "moves {0}"),
        R(r"\bveering\b", "veering", "curving", "bending"),
        R(r"\bin a curve\b", "in a curve", "along a curve", "on a curving path"),
        R(r"\balong an arc\b", "along an arc", "on a curve", "along a curved line"),
        R(r"\bhalf circle\b", "half circle", "semicircle"),
        R(r"\bgradually\b", "gradually", "progressively", "little by little"),
        R(r"\bby about (\d+) degrees\b", "by about {0} degrees", "by roughly {0} degrees", "by around {0} degrees"),
        *_WALK, *_AHEAD,
    ),
    "turn_in_place": (
        *_TURN,
        R(r"\bshuffles their feet to turn\b", "shuffles their feet to turn", "shifts their feet to turn",
          "steps around to turn"),
    ),
    "side_step": (
        R(r"\bwith (\w+) side steps\b", "with {0} side steps", "with {0} sidesteps", "using {0} side steps"),
        R(r"\bside steps\b", "side steps", "sidesteps", "steps sideways"),
        R(r"\bsteps sideways\b", "steps sideways", "steps to the side", "moves sideways"),
        R(r"\bshuffles\b", "shuffles", "edges", "scoots"),
        R(r"\btakes small steps\b", "takes small steps", "takes little steps", "makes small steps"),
        R(r"\bwithout turning\b", "without turning", "without turning around", "while still facing forward"),
    ),
    "march_in_place": (
        R(r"\bmarches\b", "marches", "steps"),
        R(r"\bstomps\b", "stomps", "stamps"),
        R(r"\balternately\b", "alternately", "in alternation", "in turn"),
        R(r"\bwithout moving\b", "without moving", "without going anywhere", "staying in the same spot"),
        R(r"\blifting their knees high\b", "lifting their knees high", "raising their knees high",
          "bringing the knees up high"),
        R(r"\bwith high knees\b", "with high knees", "with knees raised high"),
        R(r"\braising each foot a little\b", "raising each foot a little", "lifting each foot slightly",
          "lifting each foot a bit"),
        R(r"\braising the knees up high\b", "raising the knees up high", "lifting the knees high"),
    ),
    "jog": (
        R(r"\bdoes a light jog\b", "does a light jog", "goes for a light jog", "does an easy jog"),
        R(r"\bjogs\b", "jogs", "runs at a jog", "trots"),
        R(r"\bbounces lightly\b", "bounces lightly", "bounces softly", "bobs lightly"),
        R(r"\bwithout going anywhere\b", "without going anywhere", "without moving forward", "staying in the same spot"),
        *_AHEAD,
    ),
    "jump_in_place": (
        R(r"\bvertical jump(s?)\b", "vertical jump{0}", "upward jump{0}", "jump{0} straight up"),
        R(r"\bhops with both feet\b", "hops with both feet", "hops on both feet", "jumps with both feet"),
        *_JUMP,
    ),
    "jump_forward": (
        R(r"\bforward jump\b", "forward jump", "jump forward", "jump ahead"),
        R(r"\blanding on both feet\b", "landing on both feet", "landing with both feet", "touching down on both feet"),
        R(r"\bto the front\b", "to the front", "forward", "ahead"),
        *_JUMP, *_AHEAD,
    ),
    "hop_one_foot": (
        R(r"\bstanding on one leg\b", "standing on one leg", "balancing on one leg", "on one leg"),
        R(r"\bjumps on one foot\b", "jumps on one foot", "hops on one foot"),
        R(r"\bhops\b", "hops", "jumps", "bounces"),
        R(r"\blifts\b", "lifts", "raises", "picks up"),
        *_LEG_FOOT,
    ),
    "wave_one_hand": (*_WAVE, *_HAND_ARM),
    "wave_both_hands": (
        R(r"\bexcitedly\b", "excitedly", "eagerly", "with excitement"),
        R(r"\bside to side\b", "side to side", "from side to side", "back and forth"),
        R(r"\busing both arms\b", "using both arms", "with both arms", "using two arms"),
        R(r"\bwaves both hands\b", "waves both hands", "waves both arms", "waves two hands"),
        R(r"\blifts two hands\b", "lifts two hands", "raises both hands", "lifts both arms"),
        *_WAVE, *_BOTH_ARMS,
    ),
    "raise_one_arm": (
        R(r"\bholds\b", "holds", "keeps"),
        R(r"\bputs\b", "puts", "places", "holds"),
        R(r"\band lowers it\b", "and lowers it", "and brings it down", "and then lowers it"),
        R(r"\bpoints\b", "points", "gestures"),
        R(r"\bahead\b", "ahead", "forward"),
        *_LIFT_ARM, *_HAND_ARM,
    ),
    "raise_both_arms": (
        R(r"\band holds them there\b", "and holds them there", "and keeps them there", "and holds the pose"),
        R(r"\bstands still\b", "stands still", "stays still", "holds still"),
        R(r"\bfor a while\b", "for a while", "for some time"),
        R(r"\bspread\b", "spread", "spread wide", "outstretched"),
        R(r"\binto a t pose\b", "into a t pose", "into a T-pose"),
        R(r"\btoward the sky\b", "toward the sky", "toward the ceiling", "skyward"),
        R(r"\bputs\b", "puts", "places", "holds"),
        R(r"\bstretches\b", "stretches", "extends"),
        R(r"\bthen lowers them\b", "then lowers them", "then brings them down"),
        *_LIFT_ARM, *_BOTH_ARMS,
    ),
    "clap": (
        R(r"\bclaps their hands\b", "claps their hands", "claps both hands", "claps the hands together"),
        R(r"\bclaps\b", "claps", "claps hands"),
        R(r"\bapplauds\b", "applauds", "claps"),
        R(r"\bbrings both hands together\b", "brings both hands together", "puts both palms together",
          "brings the palms together"),
        R(r"\bin front of the chest\b", "in front of the chest", "at chest height", "before the chest"),
        R(r"\bwith hands raised high\b", "with hands raised high", "with the hands up high",
          "with hands held high"),
    ),
    "punch": (
        R(r"\bpunches\b", "punches", "strikes", "hits out"),
        R(r"\bthrows\b", "throws", "delivers"),
        R(r"\bboxes\b", "boxes", "spars"),
        R(r"\bjabbing\b", "jabbing", "punching"),
        R(r"\bjabs\b", "jabs", "punches", "strikes"),
        R(r"\bin a fighting stance\b", "in a fighting stance", "in a boxing stance", "in a fighter's stance"),
        R(r"\busing their\b", "using their", "with their"),
        R(r"\b" + _SIDE + r" fist\b", "{0} fist", "{0} hand"),
        R(r"\bforward\b", "forward", "ahead", "out in front"),
        *_HAND_ARM,
    ),
    "kick": (
        R(r"\bdoes a\b", "does a", "performs a", "throws a"),
        R(r"\bswings\b", "swings", "sweeps", "brings"),
        R(r"\bout in front\b", "out in front", "forward", "in front"),
        R(r"\bkicks forward\b", "kicks forward", "kicks ahead", "kicks out in front"),
        *_LEG_FOOT,
    ),
    "squat": (
        R(r"\blowers their body\b", "lowers their body", "drops their body", "lowers the body"),
        R(r"\ball the way down\b", "all the way down", "as low as possible", "fully"),
        R(r"\bhalfway\b", "halfway", "half way down", "partway"),
        R(r"\bthen stands up\b", "then stands up", "then stands back up", "then rises"),
        R(r"\brises again\b", "rises again", "comes back up", "stands up again"),
        R(r"\bperforms\b", "performs", "does", "completes"),
        R(r"\bwith arms stretched forward\b", "with arms stretched forward", "with the arms held out in front",
          "arms reaching forward"),
        R(r"\bat the sides\b", "at the sides", "by the sides", "down at the sides"),
        R(r"\bbends the knees\b", "bends the knees", "bends their knees", "flexes the knees"),
        *_SQUAT,
    ),
    "lunge": (
        R(r"\band steps back\b", "and steps back", "and returns", "and comes back"),
        R(r"\bsteps forward\b", "steps forward", "moves forward", "steps ahead"),
        R(r"\btakes a big step forward\b", "takes a big step forward", "takes a long step forward",
          "steps far forward"),
        R(r"\bdoes\b", "does", "performs"),
        R(r"\bleading with\b", "leading with", "led by", "starting with"),
        R(r"\bbends both knees\b", "bends both knees", "bends the knees", "flexes both knees"),
        R(r"\blunges forward\b", "lunges forward", "lunges ahead"),
        *_LEG_FOOT,
    ),
    "bow": (
        R(r"\bbends forward at the waist\b", "bends forward at the waist", "bends at the waist",
          "bends over at the waist"),
        R(r"\ba little\b", "a little", "slightly", "a bit"),
        R(r"\ba lot\b", "a lot", "deeply", "far"),
        R(r"\bstraightens up\b", "straightens up", "stands up straight", "returns upright"),
        R(r"\bleans the upper body forward\b", "leans the upper body forward", "tips the upper body forward",
          "inclines the torso forward"),
        R(r"\bpolitely\b", "politely", "respectfully", "courteously"),
        R(r"\bbows\b", "bows", "bows down"),
    ),
    "touch_toes": (
        R(r"\btouches their toes\b", "touches their toes", "touches the toes", "reaches their toes"),
        R(r"\bbends down\b", "bends down", "bends over", "reaches down"),
        R(r"\breaches down toward the feet\b", "reaches down toward the feet", "reaches down to the feet",
          "stretches down toward the feet"),
        R(r"\bto touch the toes\b", "to touch the toes", "to reach the toes"),
        R(r"\bstands back up\b", "stands back up", "straightens up again", "comes back up"),
        R(r"\bfolds forward at the hips\b", "folds forward at the hips", "hinges forward at the hips",
          "bends forward from the hips"),
        R(r"\bhands toward the ground\b", "hands toward the ground", "hands down to the floor",
          "reaching for the floor"),
        R(r"\bkeeping the legs straight\b", "keeping the legs straight", "with straight legs", "legs kept straight"),
        R(r"\breaches for their toes\b", "reaches for their toes", "reaches for the toes", "stretches for their toes"),
    ),
    "arm_circles": (
        R(r"\bmakes circles\b", "makes circles", "draws circles", "traces circles"),
        R(r"\brotates\b", "rotates", "turns", "spins"),
        R(r"\bin circles\b", "in circles", "round in circles", "in a circular motion"),
        R(r"\bswings\b", "swings", "whirls", "moves"),
        R(r"\bdoes arm circles\b", "does arm circles", "performs arm circles", "makes arm circles"),
        R(r"\bstretched out\b", "stretched out", "extended", "held out"),
        R(r"\bdraws\b", "draws", "traces"),
        R(r"\b(forward|backward)s\b", "{0}s", "{0}"),
    ),
    "stretch_up": (
        R(r"\bstretches both arms up\b", "stretches both arms up", "reaches both arms up", "extends both arms up"),
        R(r"\bleans\b", "leans", "tilts", "bends"),
        R(r"\btoward the ceiling\b", "toward the ceiling", "toward the sky", "up high"),
        R(r"\bbending " + _SIDE + r"\b", "bending {0}", "leaning {0}", "tilting {0}"),
        R(r"\btilting " + _SIDE + r"\b", "tilting {0}", "leaning {0}", "bending {0}"),
        R(r"\bto stretch\b", "to stretch", "for a stretch"),
        R(r"\ba standing stretch\b", "a standing stretch", "a stretch while standing"),
        R(r"\bwith hands up high\b", "with hands up high", "with the hands raised high",
          "with the hands high above"),
        R(r"^arms up\b", "arms up", "with the arms raised", "arms raised"),
        R(r"\bupward\b", "upward", "upwards", "up high"),
        R(r"\braises their arms\b", "raises their arms", "lifts their arms", "puts their arms up"),
    ),
    "stand_one_leg": (
        R(r"\bstands on\b", "stands on", "balances on", "stays on"),
        R(r"\bbalances on\b", "balances on", "stands on"),
        R(r"\bfor a while\b", "for a while", "for some time"),
        R(r"\blifts\b", "lifts", "raises"),
        R(r"\braises one knee\b", "raises one knee", "lifts one knee", "brings one knee up"),
        R(r"\band holds the pose\b", "and holds the pose", "and holds it", "and stays in that pose"),
        R(r"\bkeeps their balance\b", "keeps their balance", "stays balanced", "holds their balance"),
        *_LEG_FOOT,
    ),
    "sway": (
        R(r"\bfrom side to side\b", "from side to side", "side to side"),
        R(r"\bsways\b", "sways", "rocks"),
        R(r"\bdances\b", "dances", "grooves"),
        R(r"\brocks their body\b", "rocks their body", "sways their body"),
        R(r"\bdoes a simple dance\b", "does a simple dance", "does an easy dance", "performs a simple dance"),
        R(r"\bshifts their weight\b", "shifts their weight", "moves their weight", "transfers their weight"),
        R(r"\bto music\b", "to music", "to the music", "to a song"),
        R(r"\bgrooves\b", "grooves", "dances"),
        R(r"\bmoving rhythmically\b", "moving rhythmically", "moving in rhythm", "keeping a rhythm"),
    ),
    "look_around": (
        R(r"\bturns their head\b", "turns their head", "turns the head", "swivels their head"),
        R(r"\blooks around\b", "looks around", "looks about", "looks all around"),
        R(r"\blooks to\b", "looks to", "glances to", "turns to look to"),
        R(r"\bglances\b", "glances", "looks"),
        R(r"\bscans the surroundings\b", "scans the surroundings", "surveys the area", "looks over the surroundings"),
        R(r"\bstarting on the\b", "starting on the", "beginning on the", "starting with the"),
        R(r"\bstanding still\b", "standing still", "while standing still", "without moving"),
    ),
    "walk_then_wave": (
        R(r"\btakes a few steps\b", "takes a few steps", "walks a few steps"),
        R(r"\bafter walking ahead\b", "after walking ahead", "having walked ahead", "after walking forward"),
        *_WAVE, *_WALK, *_AHEAD, *_HAND_ARM,
    ),
    "turn_then_walk": (
        R(r"\bturns around\b", "turns around", "turns round", "spins around"),
        R(r"\bspins around\b", "spins around", "turns around", "whirls around"),
        R(r"\bafter turning\b", "after turning", "having turned"),
        R(r"\bwalks in the new direction\b", "walks in the new direction", "walks on in the new direction",
          "walks off the new way"),
        *_TURN, *_WALK, *_AHEAD,
    ),
    "squat_then_jump": (
        R(r"\bcrouches low\b", "crouches low", "squats low", "gets low"),
        R(r"\bfollowed by\b", "followed by", "and then"),
        R(r"\bfrom a squat\b", "from a squat", "out of a squat", "from a crouch"),
        R(r"\bbends the knees deeply\b", "bends the knees deeply", "bends the knees deep", "sinks deep on the knees"),
        *_SQUAT, *_JUMP,
    ),
}  # fmt: skip

#: the subjects the library's templates write (``families.SUBJECTS``), longest first
_TEMPLATE_SUBJECTS = ("the person", "a person", "someone", "somebody", "a human", "a woman", "a man")
SUBJECTS = ("a person", "someone", "a man", "a woman", "he", "she", "the man", "the woman", "the figure",
            "a character", "an adult", "the subject", "an individual", "the actor", "a performer", "a guy",
            "a girl", "a boy", "somebody", "the human")  # fmt: skip
_HIS, _HER = {"he", "the man", "a man", "a guy", "a boy"}, {"she", "the woman", "a woman", "a girl"}

FORMS = ("plain", "progressive", "we see", "the video shows", "here")
_GERUND_FORMS = {"progressive", "we see", "the video shows"}

#: the -ing form of every verb a template or a rule puts after the subject or after "and"
GERUND = {
    "advances": "advancing", "applauds": "applauding", "approaches": "approaching", "arcs": "arcing",
    "backs": "backing", "balances": "balancing", "bears": "bearing", "bends": "bending", "bobs": "bobbing",
    "bounces": "bouncing", "bows": "bowing", "boxes": "boxing", "brings": "bringing", "claps": "clapping",
    "comes": "coming", "covers": "covering", "crouches": "crouching", "curves": "curving", "dances": "dancing",
    "delivers": "delivering", "does": "doing", "draws": "drawing", "drops": "dropping", "edges": "edging",
    "extends": "extending", "faces": "facing", "flexes": "flexing", "folds": "folding", "gestures": "gesturing",
    "gets": "getting", "glances": "glancing", "goes": "going", "greets": "greeting", "grooves": "grooving",
    "halts": "halting", "heads": "heading", "hinges": "hinging", "hits": "hitting", "holds": "holding",
    "hops": "hopping", "jabs": "jabbing", "jogs": "jogging", "jumps": "jumping", "keeps": "keeping",
    "kicks": "kicking", "leans": "leaning", "leaps": "leaping", "lifts": "lifting", "looks": "looking",
    "lowers": "lowering", "lunges": "lunging", "makes": "making", "marches": "marching", "moves": "moving",
    "paces": "pacing", "performs": "performing", "picks": "picking", "pivots": "pivoting", "places": "placing",
    "points": "pointing", "punches": "punching", "puts": "putting", "raises": "raising", "reaches": "reaching",
    "retreats": "retreating", "returns": "returning", "rises": "rising", "rocks": "rocking",
    "rotates": "rotating", "runs": "running", "says": "saying", "scans": "scanning", "scoots": "scooting",
    "shifts": "shifting", "shuffles": "shuffling", "sidesteps": "sidestepping", "sinks": "sinking",
    "spars": "sparring", "spins": "spinning", "springs": "springing", "squats": "squatting",
    "stamps": "stamping", "stands": "standing", "stays": "staying", "steps": "stepping", "stomps": "stomping",
    "stops": "stopping", "straightens": "straightening", "stretches": "stretching", "strikes": "striking",
    "strolls": "strolling", "surveys": "surveying", "sways": "swaying", "sweeps": "sweeping",
    "swings": "swinging", "swivels": "swivelling", "takes": "taking", "throws": "throwing", "tilts": "tilting",
    "tips": "tipping", "touches": "touching", "traces": "tracing", "travels": "travelling", "trots": "trotting",
    "turns": "turning", "walks": "walking", "waves": "waving", "whirls": "whirling",
}  # fmt: skip

_COMPILED: dict[str, list[tuple[re.Pattern, tuple[str, ...]]]] = {}
_SUBJECT = re.compile(r"(^|, )(" + "|".join(_TEMPLATE_SUBJECTS) + r")\b")
_AFTER_AND = re.compile(
    r"(\band then |\band after that |\band next |\band |, then |, and )"
    r"((?:gradually |progressively |little by little )?)([a-z]+)\b"
)
_HOLD = "\x00"


def rules_of(family: str) -> list[tuple[re.Pattern, tuple[str, ...]]]:
    """The compiled rules a caption of ``family`` goes through: the family's own first (more
    specific), then the shared ones. A family the grammar does not know (a HumanML3D caption,
    ``""``) gets the shared rules alone."""
    if family not in _COMPILED:
        rules = (*FAMILY_RULES.get(family, ()), *SHARED)
        _COMPILED[family] = [(re.compile(r.pattern, re.I), r.options) for r in rules]
    return _COMPILED[family]


def _generator(caption: str, index: int, attempt: int) -> np.random.Generator:
    # side words blanked: a caption and its mirror draw the same choices
    key = SIDE_WORD.sub("SIDE", caption.lower())
    digest = hashlib.sha256(f"{index}|{attempt}|{key}".encode()).digest()
    return np.random.default_rng(int.from_bytes(digest[:8], "little"))


def _phrases(text: str, family: str, rng: np.random.Generator) -> str:
    held: list[str] = []

    def hold(option: str, m: re.Match) -> str:
        held.append(option.format(*((g or "").lower() for g in m.groups())))
        return f"{_HOLD}{len(held) - 1}{_HOLD}"

    for pattern, options in rules_of(family):
        text = pattern.sub(lambda m, o=options: hold(o[int(rng.integers(len(o)))], m), text)
    # a held phrase is never rewritten by a later rule; put them back
    return re.sub(f"{_HOLD}(\\d+){_HOLD}", lambda m: held[int(m.group(1))], text)


def _gerunds(text: str, start: int) -> str | None:
    """``text`` with the verb at ``start`` and every verb coordinated after it ("and", ", then")
    in -ing form; None when the verb at ``start`` has none in ``GERUND``."""
    # a verb may come after an adverb or in a compound ("gently sways", "side steps")
    m = re.match(r"((?:gently |side |gradually )?)([a-z]+)\b", text[start:])
    if m is None or m.group(2) not in GERUND:
        return None
    head, rest = text[:start], m.group(1) + GERUND[m.group(2)] + text[start + m.end() :]
    rest = _AFTER_AND.sub(lambda a: a.group(1) + a.group(2) + GERUND.get(a.group(3), a.group(3)), rest)
    return head + rest


def _subject_and_form(text: str, rng: np.random.Generator) -> str:
    m = _SUBJECT.search(text)
    subject = SUBJECTS[int(rng.integers(len(SUBJECTS)))]
    form = FORMS[int(rng.integers(len(FORMS)))]
    if m is None:  # not a template's sentence (HumanML3D): the words only
        return text
    lead = text[: m.start(2)]
    rest = text[m.end(2) :]
    if subject in _HIS or subject in _HER:
        rest = re.sub(r"\btheir\b", "his" if subject in _HIS else "her", rest)
    verb_at = len(lead) + len(subject) + 1
    plain = lead + subject + rest
    if form in _GERUND_FORMS:
        ger = _gerunds(plain, verb_at) if rest.startswith(" ") else None
        if ger is None:
            return plain
        if form == "progressive":
            return ger[:verb_at] + "is " + ger[verb_at:]
        if lead:  # the subject follows a leading clause: a gerund needs the sentence's start
            return ger[:verb_at] + "is " + ger[verb_at:]
        # the subject is the object of "we see" / "the video shows"
        obj = {"he": "him", "she": "her"}.get(subject, subject)
        return f"{form} {obj}{ger[len(subject) :]}"
    if form == "here" and not lead:
        return "here, " + plain
    return plain


def paraphrase(caption: str, family: str = "", index: int = 0) -> str:
    """Paraphrase number ``index`` of ``caption`` (a caption of ``family``): the same meaning
    in other words (module docstring). Always differs from ``caption`` where the grammar can
    change it at all; deterministic."""
    if not isinstance(caption, str) or not caption.strip():
        raise ValueError(f"paraphrase: caption {caption!r} is empty or not a string")
    base = " ".join(caption.split())
    low = base[0].lower() + base[1:]
    out = base
    for attempt in range(8):  # a draw that changed nothing is drawn again
        rng = _generator(base, index, attempt)
        out = _subject_and_form(_phrases(low, family, rng), rng)
        if rng.random() < 0.3:
            out = out[0].upper() + out[1:]
        if out.lower() != base.lower():
            return out
    return out


def paraphrases(caption: str, family: str = "", n: int = 8) -> list[str]:
    """The fixed set of ``n`` paraphrases of ``caption`` that training draws from (by index)."""
    return [paraphrase(caption, family, j) for j in range(int(n))]


def grammar_size() -> dict:
    """What the grammar holds: its rules, the distinct phrases its options write, per family
    the rules a caption of it goes through, the subjects and the sentence forms."""
    words = {o for r in SHARED for o in r.options}
    per_family = {}
    for fam, rules in FAMILY_RULES.items():
        words |= {o for r in rules for o in r.options}
        per_family[fam] = {
            "rules": len(rules) + len(SHARED),
            "options": sum(len(r.options) for r in (*rules, *SHARED)),
        }
    return {
        "shared_rules": len(SHARED), "family_rules": sum(len(r) for r in FAMILY_RULES.values()),
        "phrases": len(words), "subjects": len(SUBJECTS), "forms": len(FORMS), "gerunds": len(GERUND),
        "per_family": per_family,
    }  # fmt: skip
