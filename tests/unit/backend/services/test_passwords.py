"""The password policy: each rule refuses what it is for, with its reason, and lets
ordinary passphrases through."""

from __future__ import annotations

import pytest

from backend.services import passwords
from backend.services.errors import InvalidInput

EMAIL, NAME = "alice.liddell@example.com", "Alice Liddell"


def reason_of(password: str) -> str | None:
    try:
        passwords.check(password, email=EMAIL, name=NAME)
    except InvalidInput as exc:
        assert exc.code == "weak_password" and exc.details["field"] == "password"
        assert exc.message  # says why, for people
        return exc.details["reason"]
    return None


@pytest.mark.parametrize("password", [
    "", "short", " " * 10, " " * 40, "   123456789   ", "\t 9 chars!\n",
])
def test_length_counts_after_stripping(password: str) -> None:
    assert reason_of(password) == "too_short"


def test_the_length_limit_is_exact() -> None:
    assert reason_of("k3#v" + "q" * (passwords.MIN_LENGTH - 5)) == "too_short"
    assert reason_of("zebra fig") == "too_short"  # 9 characters
    assert reason_of("zebra figs lantern") is None


@pytest.mark.parametrize("password", ["aaaaaaaaaa", "0" * 64, "  ########## "])
def test_one_character_repeated(password: str) -> None:
    assert reason_of(password) == "repeated"


@pytest.mark.parametrize("password", [
    EMAIL, EMAIL.upper(), "alice.liddell", "  Alice Liddell  ", "aliceliddell",
    "moc.elpmaxe@lleddil.ecila",
])
def test_not_the_e_mail_address_or_the_name(password: str) -> None:
    assert reason_of(password) == "personal"


@pytest.mark.parametrize("password", ["password123", "QWERTYUIOP", "1234567890",
                                      "iloveyou12"])
def test_the_most_common_passwords(password: str) -> None:
    assert reason_of(password) == "common"


@pytest.mark.parametrize("password", ["qwertzuiop", "abcabcabcabc", "aliceliddell1",
                                      "zzzzzzzzzzy"])
def test_zxcvbn_refuses_the_guessable(password: str) -> None:
    assert reason_of(password) == "guessable"


@pytest.mark.parametrize("password", ["correct horse battery", "Tr0ub4dor&3x plus",
                                      "my cat eats olives at noon", "x7#Lp!q2Vr"])
def test_ordinary_passphrases_pass(password: str) -> None:
    assert reason_of(password) is None


def test_a_very_long_password_is_scored_on_its_first_72_characters(monkeypatch) -> None:
    """zxcvbn's work grows with the length (and it refuses more than 72 characters), so
    only the start is scored: a 1,008-character password is accepted, not a 500 or a
    slow request."""
    from backend.services import passwords

    seen: list[str] = []
    real = passwords.zxcvbn

    def spy(password: str, user_inputs=None):
        seen.append(password)
        return real(password, user_inputs=user_inputs)

    monkeypatch.setattr(passwords, "zxcvbn", spy)
    assert reason_of("a fine passphrase " * 56) is None  # 1008 characters
    assert [len(p) for p in seen] == [72]
