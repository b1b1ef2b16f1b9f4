"""What every output states: the meaning of each null, mode, correction, family and letters.

The sentences `compare`, `report` and the session views print beside their numbers (docs/compare.md,
"What is assumed"), written once. Keys are the words of lbmstats.vocabulary (tests check that they
match). Plain strings, no imports: the session's status table reads them at start-up.
"""

from __future__ import annotations

NULLS: dict[str, str] = {  # keys: vocabulary.NULLS
    "independent": ("equal success probability on every initial condition, and the two rollouts of a "
                    "pair independent given it; calibrated at the worst case p = 1/2, where a pair is "
                    "discordant with probability 1/2"),
    "discordant": ("equal success probability on every initial condition, with any dependence within a "
                   "pair; calibrated as if every pair were discordant (a fair coin between the two "
                   "policies)"),
}
MODES: dict[str, str] = {  # keys: vocabulary.MODES
    "strict": "strict: P(declare a>b) + P(declare b>a) <= the pair's level",
    "per-direction": "per-direction: each side <= the pair's level on its own, up to twice it in total",
}
CORRECTION_MEANINGS: dict[str, str] = {  # keys: vocabulary.CORRECTIONS
    "bonferroni": "Bonferroni: each of the m pairs at alpha/m",
    "holm": ("Holm's sequentially rejective procedure over the m pairs: while u pairs are undecided each "
             "is tested at alpha/u, and a decided pair's level passes to the undecided ones"),
    "shaffer": ("Shaffer's logically restricted sequentially rejective procedure over the m pairs: undecided "
                "pairs are tested at alpha/t, t = the most pairs that can still be truly equal"),
}
FAMILY = ("the m = k(k-1)/2 pairs of policies of one group (one task, or the aggregate of an outer "
          "group's tasks, for one metric); groups are not corrected against each other")
LETTERS = ("policies sharing a letter were not shown different at the family-wise alpha; a shared "
           "letter does not mean they are equivalent")
BATCH_NULLS: dict[str, str] = {
    "barnard": "equal success probability, rollouts independent (Barnard's exact test, unpaired)",
    "mcnemar": ("a discordant pair equally likely to favour either policy, any dependence within a pair "
                "(McNemar's exact test, paired)"),
    "welch": "equal mean task completion (Welch's t-test, unequal variances; approximate)",
}
