"""Caption text helpers shared by every motion source: side-word mirroring, numbers."""

from __future__ import annotations

import re

# HumanML3D mirrors captions by swapping these words (and their capitalised forms)
_SWAPS = {
    "left": "right",
    "right": "left",
    "clockwise": "counterclockwise",
    "counterclockwise": "clockwise",
    "counter-clockwise": "clockwise",
    "anticlockwise": "clockwise",
    "anti-clockwise": "clockwise",
}
_WORD = re.compile(
    r"\b(counter-clockwise|anti-clockwise|counterclockwise|anticlockwise|clockwise|left|right)\b", re.I
)


def mirror_caption(text: str) -> str:
    """Swap left/right (and clockwise/counterclockwise) words, keeping capitalisation."""

    def swap(m: re.Match) -> str:
        word = m.group(0)
        out = _SWAPS[word.lower()]
        return out.capitalize() if word[0].isupper() else out

    return _WORD.sub(swap, text)


_NUMBER_WORDS = ["zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten"]
_TIMES = {1: "once", 2: "twice", 3: "three times", 4: "four times", 5: "five times"}


def number_word(n: int) -> str:
    return _NUMBER_WORDS[n] if 0 <= n < len(_NUMBER_WORDS) else str(n)


def times_word(n: int) -> str:
    """1 -> "once", 2 -> "twice", 3 -> "three times"."""
    return _TIMES.get(n, f"{number_word(n)} times")
