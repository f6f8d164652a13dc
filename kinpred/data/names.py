"""HHI-Assist file names: who is in a take, whose file it is, and which task and maneuver it records.

A take is two BVH files, one per person, named like
``AA(CG)_RM(CR)_FullAssist_Take 1 [2023-07-26]_AA_50.bvh`` and ``..._RM_50.bvh``: caregiver and care
receiver initials with their role tags, the maneuver token, the take number and date, then the initials of
the person whose motion the file holds. Older takes tag the roles ``(P1)``/``(P2)``; kinpred reads P1 as the
caregiver (the manifest is where a user corrects a take where that is wrong).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from kinpred.data.manifest import TASKS
from kinpred.errors import KinpredError

# Misspelled initials seen in the dataset, as the official code corrects them (exact, case-sensitive).
INITIAL_CORRECTIONS: dict[str, str] = {"LP": "LPR", "PR": "LPR", "HK": "HKG", "KG": "HKG", "cD": "ED", "cC": "EC"}

# Role tags in file names -> role. (P1) is the caregiver by the convention of the older takes.
ROLE_TAGS: dict[str, str] = {"CG": "cg", "CR": "cr", "P1": "cg", "P2": "cr"}

_FILE_NAME = re.compile(
    r"^(?P<first>[A-Za-z]+)\((?P<first_tag>[A-Za-z0-9]+)\)_(?P<second>[A-Za-z]+)\((?P<second_tag>[A-Za-z0-9]+)\)_"
    r"(?P<token>.+?)_Take\s*(?P<take>\d+)\s*(?:\[(?P<date>[^\]]*)\])?"
    r"_(?P<owner>[A-Za-z]+)(?:_(?P<suffix>\d+))?\.bvh$",
    re.IGNORECASE,
)

# Words in a maneuver token (lower case, letters and digits only) that name the task or the maneuver.
_TASK_WORDS: dict[str, int] = {"chair": 1, "sittostand": 1, "sit2stand": 1, "bed": 2, "laytosit": 2, "lay2sit": 2,
                               "floor": 3, "ground": 3, "laytostand": 3, "lay2stand": 3,
                               "unconstrained": 4, "free": 4}
_MANEUVER_WORDS: dict[str, str] = {"lever": "lever", "hug": "front_assist", "front": "front_assist",
                                   "side": "side_assist", "full": "full_assist"}
# A token that names a maneuver but no task: the task with the most takes of that maneuver in Table I.
DEFAULT_TASK_FOR_MANEUVER: dict[str, int] = {"side_assist": 1, "front_assist": 1, "full_assist": 2, "lever": 1}


def normalize_initials(initials: str) -> str:
    """Participant initials with the known misspellings corrected, upper case (``"cD"`` -> ``"ED"``)."""
    return INITIAL_CORRECTIONS.get(initials, initials).upper()


def normalize_pair(pair: str) -> str:
    """A ``CG-CR`` pair name with each side's initials normalized (``"BC-LP"`` -> ``"BC-LPR"``)."""
    return "-".join(normalize_initials(part) for part in pair.split("-"))


@dataclass(frozen=True)
class TakeFileName:
    """What one BVH file name says. Initials are normalized; ``role`` is ``"cg"`` or ``"cr"``."""

    cg: str
    cr: str
    maneuver_token: str
    take: int
    date: str | None
    owner: str
    role: str

    @property
    def take_name(self) -> str:
        """The take's name in the manifest, e.g. ``"FullAssist_Take 1 [2023-07-26]"`` (unique within a pair)."""
        return f"{self.maneuver_token}_Take {self.take}" + (f" [{self.date}]" if self.date else "")

    @property
    def pair(self) -> str:
        return f"{self.cg}-{self.cr}"


def parse_take_filename(name: str) -> TakeFileName:
    """Parse an HHI-Assist BVH file name (no directory); raise KinpredError if it is not in that pattern."""
    match = _FILE_NAME.match(name)
    if match is None:
        raise KinpredError("file name is not in the HHI-Assist pattern "
                           "'CG(CG)_CR(CR)_<maneuver>_Take <n> [<date>]_<owner>_<n>.bvh'", path=name)
    people: dict[str, str] = {}
    for person, tag in (("first", "first_tag"), ("second", "second_tag")):
        role = ROLE_TAGS.get(match[tag].upper())
        if role is None:
            raise KinpredError(f"unknown role tag ({match[tag]}); expected one of "
                               + ", ".join(f"({t})" for t in ROLE_TAGS), path=name)
        if role in people:
            raise KinpredError(f"both people are tagged as {role.upper()}", path=name)
        people[role] = normalize_initials(match[person])
    owner = normalize_initials(match["owner"])
    roles = [role for role, initials in people.items() if initials == owner]
    if len(roles) != 1:
        raise KinpredError(f"the file's owner {match['owner']!r} is " + ("neither" if not roles else "both")
                           + f" of {people['cg']} (CG) and {people['cr']} (CR)", path=name)
    return TakeFileName(people["cg"], people["cr"], match["token"], int(match["take"]),
                        (match["date"] or "").strip() or None, owner, roles[0])


@dataclass(frozen=True)
class ManeuverGuess:
    """The (task, maneuver) a maneuver token maps to; ``ambiguity`` says why it is a default, else None."""

    task: int
    maneuver: str
    ambiguity: str | None = None


def maneuver_from_token(token: str) -> ManeuverGuess:
    """Map a maneuver token (``"ChairLever"``, ``"FullAssist"``, ...) to a task of Table I and its maneuver.

    A token that names the maneuver but not the task (``"SideAssist"``) gets the task with the most such
    takes in Table I and an ``ambiguity`` note; one that names nothing known raises KinpredError.
    """
    words = re.sub(r"[^a-z0-9]", "", token.lower())
    tasks = {task for word, task in _TASK_WORDS.items() if word in words}
    maneuvers = {maneuver for word, maneuver in _MANEUVER_WORDS.items() if word in words}
    if 4 in tasks and len(tasks) == 1:
        return ManeuverGuess(4, "unconstrained")
    if len(tasks) > 1 or len(maneuvers) > 1 or not (tasks or maneuvers):
        raise KinpredError(f"maneuver token {token!r} is not recognized; set task and maneuver in manifest.csv")
    if tasks:
        task = tasks.pop()
        allowed = TASKS[task][1]
        maneuver = maneuvers.pop() if maneuvers else (allowed[0] if len(allowed) == 1 else None)
        if maneuver not in allowed:
            raise KinpredError(f"maneuver token {token!r}: task {task} ({TASKS[task][0]}) has the maneuvers "
                               f"{', '.join(allowed)}; set task and maneuver in manifest.csv")
        return ManeuverGuess(task, maneuver)
    maneuver = maneuvers.pop()
    candidates = [task for task, (_, allowed) in TASKS.items() if maneuver in allowed]
    task = DEFAULT_TASK_FOR_MANEUVER[maneuver]
    if len(candidates) == 1:
        return ManeuverGuess(task, maneuver)
    others = " or ".join(str(t) for t in candidates)
    return ManeuverGuess(task, maneuver, f"maneuver token {token!r} names no task (could be task {others}); "
                                         f"used task {task} ({TASKS[task][0]})")
