"""The password policy: refuse passwords that are trivially guessed, saying why.

In order, a password is refused when it is shorter than :data:`MIN_LENGTH` once the
spaces around it are taken off, is one character repeated, is (or is the reverse of)
the account's e-mail address, its part before the ``@`` or its name, is one of the most
common passwords (a short list kept here), or when zxcvbn (Dropbox's estimator, the
``zxcvbn`` package) scores it below :data:`MIN_SCORE` (on its 0-4 scale). The first reason is
the message; every refusal is :class:`InvalidInput` with code ``weak_password`` and
``details.reason`` naming the rule.
"""

from __future__ import annotations

from zxcvbn import zxcvbn

from backend.services.errors import InvalidInput

MIN_LENGTH = 10
#: zxcvbn's "somewhat guessable" and above: at least 10^6 guesses (with argon2 hashing
#: and the log-in limits, out of reach online).
MIN_SCORE = 2
#: zxcvbn's work grows with the length and it refuses more than 72 characters: the
#: first 72 are scored (a longer password is at least as strong as its start).
_SCORED = 72

#: The most common passwords of at least MIN_LENGTH characters in published leak lists.
COMMON = frozenset({
    "1234567890", "0987654321", "1q2w3e4r5t", "qwertyuiop", "1qaz2wsx3edc", "password12",
    "password123", "password1234", "passw0rd123", "iloveyou12", "qwerty1234", "qwerty12345",
    "1234qwerty", "asdfghjkl1", "zxcvbnm123", "abcdefghij", "abcd123456", "123456789a",
    "a123456789", "letmein123", "welcome123", "football12", "baseball12", "princess12",
    "sunshine12", "monkey1234", "dragon1234", "trustno1234", "changeme12", "administrator",
    "photocollage", "correcthorsebatterystaple", "1111111111", "123123123123",
})


def _refuse(reason: str, message: str) -> InvalidInput:
    return InvalidInput(message, code="weak_password",
                        details={"field": "password", "reason": reason})


def _personal(email: str, name: str) -> set[str]:
    """What a password must not be: the address, its local part, the name (lower case,
    spaces removed)."""
    email = email.strip().lower()
    words = {email, email.split("@")[0], "".join(name.lower().split())}
    return {word for word in words if word}


def check(password: str, *, email: str = "", name: str = "") -> None:
    """Raise :class:`InvalidInput` (``weak_password``) if ``password`` is trivially weak."""
    stripped = password.strip()
    if len(stripped) < MIN_LENGTH:
        raise _refuse("too_short", f"the password needs at least {MIN_LENGTH} characters "
                      "(spaces at the start and end do not count)")
    if len(set(stripped)) == 1:
        raise _refuse("repeated", "the password is one character repeated: use words or "
                      "a mix of characters")
    squashed = "".join(stripped.lower().split())
    if squashed in _personal(email, name) or squashed[::-1] in _personal(email, name):
        raise _refuse("personal", "the password is your e-mail address or name: choose "
                      "something others cannot know")
    if squashed in COMMON:
        raise _refuse("common", "the password is one of the most common passwords: "
                      "choose another")
    result = zxcvbn(stripped[:_SCORED], user_inputs=sorted(_personal(email, name)))
    if result["score"] < MIN_SCORE:
        hint = result["feedback"]["warning"] or " ".join(result["feedback"]["suggestions"])
        hint = hint[:1].lower() + hint[1:]
        raise _refuse("guessable", "the password is too easy to guess"
                      + (f" ({hint.rstrip('.')})" if hint else "")
                      + ": a few unusual words together make a strong one")
