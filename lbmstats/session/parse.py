"""Parsing of the operator's answers (shared by the live loop and `record`)."""

from __future__ import annotations

from lbmstats.session.errors import SessionError

_YES = {"y", "yes", "1", "true", "t"}
_NO = {"n", "no", "0", "false", "f"}


def parse_yes_no(text: str, what: str = "success") -> bool:
    """An operator's yes/no answer (y/yes/1/true/t or n/no/0/false/f, any case).

    Parameters
    ----------
    text : str
        The answer.
    what : str
        What was asked, for the message.

    Returns
    -------
    bool
        True for yes.

    Raises
    ------
    SessionError
        Neither yes nor no.
    """
    t = text.strip().lower()
    if t in _YES:
        return True
    if t in _NO:
        return False
    raise SessionError(f"{what} '{text}' is not yes or no")


def parse_milestones(text: str, expected: int) -> list[bool]:
    """Milestone answers as "1,1,0", "y,y,n", "1 1 0" or "110"; exactly `expected` of them.

    Parameters
    ----------
    text : str
        The answers.
    expected : int
        Milestones of the rubric.

    Returns
    -------
    list of bool
        One answer per milestone, in rubric order.

    Raises
    ------
    SessionError
        An answer that is not 1/0 or y/n, or the wrong number of answers.
    """
    t = text.strip()
    if "," in t or " " in t:
        items = [x for x in t.replace(",", " ").split() if x]
    else:
        items = list(t)
    answers = []
    for i, x in enumerate(items, start=1):
        try:
            answers.append(parse_yes_no(x, what=f"milestone answer {i}"))
        except SessionError:
            raise SessionError(f"milestone answer {i} '{x}' is not 1/0 or y/n") from None
    if len(answers) != expected:
        raise SessionError(f"expected {expected} milestone answers, got {len(answers)}")
    return answers


def outcome_contradiction(success: bool | None, milestones: list[bool] | tuple[bool, ...] | None) -> str | None:
    """Why a success answer and the milestone answers disagree, or None when they agree.

    Not an error: a policy can succeed without a latched milestone (the mug pushed onto the
    coaster without a grasp), and fail after reaching every milestone (the object dropped after
    the last one); both are shown as a note so the operator can check the answers.

    Parameters
    ----------
    success : bool or None
        The success answer (None: not given).
    milestones : list or tuple of bool or None
        The milestone answers (None or empty: no rubric).

    Returns
    -------
    str or None
        The note to show, or None.
    """
    if success is None or not milestones:
        return None
    reached = sum(bool(m) for m in milestones)
    if success and reached < len(milestones):
        return f"success although only {reached} of {len(milestones)} milestones were reached"
    if not success and reached == len(milestones):
        return "failure although every milestone was reached"
    return None
