"""HHI-Assist file names: roles, misspelled initials, maneuver tokens."""

import pytest

from kinpred.data.names import maneuver_from_token, normalize_pair, parse_take_filename
from kinpred.errors import KinpredError


def test_cg_cr_name_gives_roles_take_and_date():
    cg_file = parse_take_filename("AA(CG)_RM(CR)_FullAssist_Take 1 [2023-07-26]_AA_50.bvh")
    cr_file = parse_take_filename("AA(CG)_RM(CR)_FullAssist_Take 1 [2023-07-26]_RM_50.bvh")
    assert (cg_file.cg, cg_file.cr, cg_file.maneuver_token, cg_file.take, cg_file.date) == \
        ("AA", "RM", "FullAssist", 1, "2023-07-26")
    assert (cg_file.owner, cg_file.role) == ("AA", "cg")
    assert (cr_file.owner, cr_file.role) == ("RM", "cr")
    assert cg_file.take_name == cr_file.take_name == "FullAssist_Take 1 [2023-07-26]"
    assert cg_file.pair == "AA-RM"


def test_role_tags_decide_roles_not_their_order():
    parsed = parse_take_filename("RM(CR)_AA(CG)_ChairLever_Take 12 [2023-08-01]_RM_50.bvh")
    assert (parsed.cg, parsed.cr, parsed.role, parsed.take) == ("AA", "RM", "cr", 12)


def test_p1_is_the_caregiver_and_date_is_optional():
    parsed = parse_take_filename("SC(P1)_PH(P2)_SideAssist_Take 3_PH_50.bvh")
    assert (parsed.cg, parsed.cr, parsed.role, parsed.date) == ("SC", "PH", "cr", None)
    assert parsed.take_name == "SideAssist_Take 3"


@pytest.mark.parametrize("written, expected", [("LP", "LPR"), ("PR", "LPR"), ("HK", "HKG"), ("KG", "HKG"),
                                               ("cD", "ED"), ("cC", "EC"), ("CC", "CC")])
def test_known_misspellings_are_corrected_in_initials_and_owner(written, expected):
    parsed = parse_take_filename(f"BC(CG)_{written}(CR)_BedHug_Take 2 [2023-07-27]_{written}_50.bvh")
    assert (parsed.cr, parsed.owner, parsed.role) == (expected, expected, "cr")


def test_pair_folder_names_are_normalized():
    assert normalize_pair("BC-LP") == "BC-LPR"
    assert normalize_pair("cD-GG") == "ED-GG"


@pytest.mark.parametrize("name", [
    "AA_RM_FullAssist_Take 1_AA_50.bvh",                        # no role tags
    "AA(CG)_RM(CG)_FullAssist_Take 1_AA_50.bvh",                # two caregivers
    "AA(CG)_RM(XX)_FullAssist_Take 1_AA_50.bvh",                # unknown tag
    "AA(CG)_RM(CR)_FullAssist_Take 1 [2023-07-26]_ZZ_50.bvh",   # owner is neither person
    "AA(CG)_RM(CR)_FullAssist_1_AA_50.bvh",                     # no take number
])
def test_names_outside_the_pattern_are_refused(name):
    with pytest.raises(KinpredError):
        parse_take_filename(name)


# The generator's tokens (CONTRACTS) and the task / maneuver of Table I each stands for.
@pytest.mark.parametrize("token, task, maneuver", [
    ("ChairSideAssist", 1, "side_assist"), ("ChairLever", 1, "lever"), ("ChairHug", 1, "front_assist"),
    ("BedFullAssist", 2, "full_assist"), ("BedSideAssist", 2, "side_assist"), ("BedHug", 2, "front_assist"),
    ("FloorFullAssist", 3, "full_assist"), ("Unconstrained", 4, "unconstrained"),
    ("Lever", 1, "lever"), ("SitToStand_FrontAssist", 1, "front_assist"), ("Floor", 3, "full_assist"),
])
def test_unambiguous_tokens(token, task, maneuver):
    guess = maneuver_from_token(token)
    assert (guess.task, guess.maneuver, guess.ambiguity) == (task, maneuver, None)


@pytest.mark.parametrize("token, task, maneuver", [
    ("FullAssist", 2, "full_assist"), ("SideAssist", 1, "side_assist"), ("Hug", 1, "front_assist"),
    ("FrontAssist", 1, "front_assist"),
])
def test_ambiguous_tokens_get_the_documented_default_and_a_note(token, task, maneuver):
    guess = maneuver_from_token(token)
    assert (guess.task, guess.maneuver) == (task, maneuver)
    assert token in guess.ambiguity and "could be task" in guess.ambiguity


@pytest.mark.parametrize("token", ["Dance", "ChairBed", "BedLever", "SideHug"])
def test_unknown_or_contradictory_tokens_are_refused(token):
    with pytest.raises(KinpredError, match="manifest.csv"):
        maneuver_from_token(token)
