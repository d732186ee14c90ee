"""Joint roles (pelvis, chest, hands, feet, ...) found from the hierarchy, helped by names.

The tree's shape decides first: the pelvis is the first joint below the root with
three or more children (spine and two legs), the chest the first branching joint
up the spine (neck and two arms), the head chain the shortest of the chest's
branches. Names then place the elbow and hand in an arm chain and the knee and
foot in a leg chain, so that e.g. Perfume's ``RightShoulder`` (the upper arm) and
Bandai's ``UpperArm_L`` both become the shoulder. Left and right come from names,
else from the rest pose (+X is the character's left, the BVH convention).
"""
from __future__ import annotations

import re

import numpy as np

from ..errors import BVHError
from .skeleton import Skeleton

SIDES = ("left", "right")
LIMB_ROLES = ("shoulder", "elbow", "hand", "hip", "knee", "foot", "toe")
_HAND = ("hand", "wrist")
_ELBOW = ("elbow", "forearm", "lowerarm", "lower_arm")
_FOOT = ("foot", "ankle")
_TOE = ("toe",)


def _subtree_sizes(sk: Skeleton) -> np.ndarray:
    sizes = np.ones(sk.n_joints, dtype=int)
    for j in range(sk.n_joints - 1, 0, -1):
        if sk.parents[j] >= 0:
            sizes[sk.parents[j]] += sizes[j]
    return sizes


def _chain(sk: Skeleton, start: int, sizes: np.ndarray) -> list[int]:
    """From ``start`` down, always into the largest child subtree (past finger branches)."""
    chain = [start]
    while kids := sk.children(chain[-1]):
        chain.append(max(kids, key=lambda c: sizes[c]))
    return chain


def _rest_positions(sk: Skeleton) -> np.ndarray:
    pos = np.zeros((sk.n_joints, 3))
    for j in range(1, sk.n_joints):
        pos[j] = pos[sk.parents[j]] + sk.offsets[j]
    return pos


def name_side(name: str) -> str | None:
    """'left', 'right' or None from a joint name (LeftArm, UpperArm_L, l_hip, RHand ...)."""
    low = name.lower()
    if "left" in low:
        return "left"
    if "right" in low:
        return "right"
    tokens = re.findall(r"[A-Z]?[a-z]+|[A-Z]+(?![a-z])|\d+", name.split(":")[-1])
    tokens = [t.lower() for t in tokens]
    if "l" in tokens:
        return "left"
    if "r" in tokens:
        return "right"
    return None


def _named(sk: Skeleton, chain: list[int], words: tuple[str, ...]) -> int | None:
    for j in chain:
        low = sk.names[j].lower()
        if any(w in low for w in words):
            return j
    return None


def _arm(sk: Skeleton, chain: list[int]) -> dict[str, int]:
    if len(chain) < 3:
        raise BVHError(f"arm chain from '{sk.names[chain[0]]}' has fewer than 3 joints")
    hand = _named(sk, chain, _HAND)
    if hand is None or chain.index(hand) < 2:
        hand = chain[3] if len(chain) >= 4 else chain[2]
    elbow = _named(sk, chain[:chain.index(hand)], _ELBOW)
    if elbow is None or chain.index(elbow) < 1:
        elbow = sk.parents[hand]
    return {"shoulder": int(sk.parents[elbow]), "elbow": int(elbow), "hand": int(hand)}


def _leg(sk: Skeleton, chain: list[int]) -> dict[str, int]:
    if len(chain) < 3:
        raise BVHError(f"leg chain from '{sk.names[chain[0]]}' has fewer than 3 joints")
    foot = _named(sk, chain, _FOOT)
    if foot is None or chain.index(foot) < 2:
        foot = chain[2]
    toe = _named(sk, chain[chain.index(foot) + 1:], _TOE)
    if toe is None:
        after = chain[chain.index(foot) + 1:]
        toe = after[0] if after else foot
    knee = int(sk.parents[foot])
    return {"hip": int(sk.parents[knee]), "knee": knee, "foot": int(foot), "toe": int(toe)}


def _sided(sk: Skeleton, roots: list[int], rest: np.ndarray) -> tuple[int, int]:
    """Order two branch roots as (left, right)."""
    a, b = roots
    sa, sb = name_side(sk.names[a]), name_side(sk.names[b])
    if sa and sb and sa != sb:
        return (a, b) if sa == "left" else (b, a)
    return (a, b) if rest[a, 0] >= rest[b, 0] else (b, a)


def find_roles(sk: Skeleton) -> dict[str, int]:
    """Role name -> joint index.

    Roles: pelvis, spine, chest, neck, head and, for each side, ``left_shoulder``
    (upper arm), ``left_elbow``, ``left_hand``, ``left_hip`` (thigh), ``left_knee``,
    ``left_foot``, ``left_toe`` (the foot itself when there is no toe joint).
    Raises BVHError when the hierarchy is not a humanoid one.
    """
    sizes = _subtree_sizes(sk)
    rest = _rest_positions(sk)
    pelvis = 0
    while len(sk.children(pelvis)) < 3:
        kids = sk.children(pelvis)
        if len(kids) != 1:
            raise BVHError(f"no pelvis: no joint below '{sk.names[0]}' branches into a spine and two legs")
        pelvis = kids[0]
    kids = sorted(sk.children(pelvis), key=lambda c: -sizes[c])
    spine, legs = kids[0], kids[1:]
    if len(legs) > 2:  # a tail or props: the legs are the two deepest branches
        legs = sorted(legs, key=lambda c: -len(_chain(sk, c, sizes)))[:2]
    chest = spine
    while len(sk.children(chest)) < 3:
        up = sk.children(chest)
        if len(up) != 1:
            raise BVHError(f"no chest: the spine from '{sk.names[spine]}' does not branch into a neck and two arms")
        chest = up[0]
    branches = sk.children(chest)
    named_head = [c for c in branches if _named(sk, _chain(sk, c, sizes), ("neck", "head")) is not None]
    head_root = named_head[0] if len(named_head) == 1 else min(branches, key=lambda c: sizes[c])
    arms = sorted((c for c in branches if c != head_root), key=lambda c: -sizes[c])[:2]
    head_chain = _chain(sk, head_root, sizes)
    head = _named(sk, head_chain, ("head",))
    roles = {"pelvis": pelvis, "spine": spine, "chest": chest, "neck": head_root,
             "head": head if head is not None else head_chain[-1]}
    for side, arm_root in zip(SIDES, _sided(sk, arms, rest)):
        roles.update({f"{side}_{k}": v for k, v in _arm(sk, _chain(sk, arm_root, sizes)).items()})
    for side, leg_root in zip(SIDES, _sided(sk, legs, rest)):
        roles.update({f"{side}_{k}": v for k, v in _leg(sk, _chain(sk, leg_root, sizes)).items()})
    return {k: int(v) for k, v in roles.items()}


def mirror_pairs(sk: Skeleton) -> np.ndarray:
    """Index array [J]: the joint that plays each joint's part on the other side (itself on the midline)."""
    roles = find_roles(sk)
    partner = np.arange(sk.n_joints)

    def pair(a: int, b: int) -> None:
        partner[a], partner[b] = b, a
        for ca, cb in zip(sk.children(a), sk.children(b)):
            pair(ca, cb)

    for limb in ("shoulder", "hip"):
        la, ra = roles[f"left_{limb}"], roles[f"right_{limb}"]
        while sk.parents[la] not in (roles["chest"], roles["pelvis"]) and sk.parents[la] != sk.parents[ra]:
            la, ra = sk.parents[la], sk.parents[ra]
        pair(la, ra)
    return partner
