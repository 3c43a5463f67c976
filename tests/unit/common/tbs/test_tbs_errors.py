"""TBS errors: where (column and caret), what was expected in words, suggestions, and bad text."""

from __future__ import annotations

import pytest
from support import leaked_grammar_names

from common.errors import UserError
from common.tbs import (
    MAX_CONSTRAINT_DEPTH,
    MAX_LENGTH,
    CommandTooLongError,
    ControlCharacterError,
    EmptyCommandError,
    TbsError,
    TbsSyntaxError,
    parse,
)

pytestmark = pytest.mark.unit

RELATION_WORDS = "a spatial relation such as left, right, behind, front, around, near, away or between"


def error_of(text: str) -> TbsError:
    with pytest.raises(TbsError) as caught:
        parse(text)
    return caught.value


def caret_under(error: TbsError) -> str:
    """The text shown above the caret, from the caret on."""
    _, shown, caret = str(error).split("\n")
    return shown[caret.index("^") :]


@pytest.mark.parametrize(
    ("text", "word", "suggestion", "kind"),
    [
        ("Navigate to the car behnid the building", "behnid", "behind", "relation"),
        ("Navigate to car behnid building", "behnid", "behind", "relation"),
        ("Nagivate to the car", "Nagivate", "navigate", "action"),
        ("Navigate quikly to the car", "quikly", "quickly", "mode"),
        ("Navigate covertyl to the car", "covertyl", "covertly", "mode"),
        ("navigate to the car lfet of the tree", "lfet", "left", "relation"),
        ("navigate to the car near the tree adn left of the wall", "adn", "and", "operator"),
    ],
)
def test_misspelt_keywords_get_a_suggestion_and_a_caret(
    text: str, word: str, suggestion: str, kind: str
) -> None:
    error = error_of(text)
    assert isinstance(error, TbsSyntaxError)
    assert error.suggestion == suggestion
    assert error.column == text.index(word) + 1
    assert f"unknown {kind} '{word}': did you mean '{suggestion}'?" in str(error)
    assert caret_under(error).startswith(word)


@pytest.mark.parametrize(
    "text", ["navigate to the Ford", "navigate to the bright building", "navigate to the car near Bay"]
)
def test_names_close_to_keywords_but_not_misspellings_still_parse(text: str) -> None:
    assert parse(text).action == "navigate"


def test_a_quoted_name_is_never_taken_for_a_misspelling_nor_a_keyword() -> None:
    assert parse('navigate "quikly" to the car').direct_object == "Quikly"
    assert parse('navigate to the "front door"').goal.label == "FrontDoor"


@pytest.mark.parametrize(
    ("text", "column", "expected"),
    [
        ("navigate to car near", 21, "an object such as 'the building' or 'fire hydrant'"),
        ("navigate to car near tree or", 29, RELATION_WORDS),
        ("navigate quickly", 17, RELATION_WORDS),
        ("navigate (near car", 19, "')'"),
        ("navigate to to the car", 13, "an object such as 'the building' or 'fire hydrant'"),
        ("navigate to car. now", 18, "the end of the command"),
        ("navigate to car near tree )", 27, "the end of the command"),
    ],
)
def test_syntax_errors_say_where_and_what_was_expected(text: str, column: int, expected: str) -> None:
    error = error_of(text)
    assert error.column == column
    assert expected in error.expected
    assert f"column {column}" in error.summary
    assert expected in error.summary
    assert not leaked_grammar_names(str(error), text)
    assert str(error).split("\n")[2].index("^") - 2 == column - 1


def test_expected_words_are_exact_not_lalr_leftovers() -> None:
    # After "(near car" a name may go on, or 'and', 'or', ')' may come; not just what LALR reduced to.
    error = error_of("navigate to the house (near car")
    assert error.expected == ("'and'", "'or'", "')'")


@pytest.mark.parametrize(
    ("text", "column", "words"),
    [
        ("navigate to the car next the tree", 21, "'next to'"),
        ("navigate to the car close the tree", 21, "'close to'"),
        ("navigate to the car that near the tree", 21, "'that is'"),
    ],
)
def test_a_keyword_out_of_its_phrase_names_the_phrase(text: str, column: int, words: str) -> None:
    error = error_of(text)
    assert error.column == column
    assert words in error.summary


@pytest.mark.parametrize(
    ("text", "column", "words"),
    [
        ("navigate around the building near the car and left of the tree", 30, "goal is 'to'"),
        ("search for the car near the tree behind the house", 34, "side by side"),
        ("navigate around the building to the car near the tree behind the house", 0, "unexpected"),
        ("navigate not near the car", 10, "not a constraint list"),
        ("navigate to the car @ home", 21, "unexpected character '@'"),
        ('navigate to the "car', 17, "never closed"),
        ('navigate to "--"', 13, "a quoted name needs a letter"),
        ("navigate to car, tree", 16, "unexpected ','"),
        ("navigate to the front door", 17, "put the name in double quotes"),
    ],
)
def test_structural_errors_name_the_place(text: str, column: int, words: str) -> None:
    error = error_of(text)
    if column:
        assert error.column == column
    assert words in error.summary


def test_nesting_deeper_than_the_limit_is_refused() -> None:
    limit = MAX_CONSTRAINT_DEPTH
    assert parse("navigate to car " + "not " * (limit - 1) + "near tree").goal.constraints is not None
    error = error_of("navigate to car " + "not " * limit + "near tree")
    assert error.column == len("navigate to car ") + 1
    assert f"the limit is {limit}" in error.summary


@pytest.mark.parametrize("text", ["", " ", "\t\n ", "\r\n"])
def test_empty_text_has_its_own_message(text: str) -> None:
    error = error_of(text)
    assert isinstance(error, EmptyCommandError)
    assert error.column is None
    assert "empty" in str(error)


@pytest.mark.parametrize(
    ("text", "column"), [("navigate\x00 to car", 9), ("\x1b[31mnavigate to car", 1), ("to\x7f", 3)]
)
def test_control_characters_have_their_own_message(text: str, column: int) -> None:
    error = error_of(text)
    assert isinstance(error, ControlCharacterError)
    assert error.column == column
    assert f"U+{ord(text[column - 1]):04X}" in str(error)
    assert not any(ord(ch) < 32 and ch != "\n" for ch in str(error))


def test_absurd_length_has_its_own_message_and_the_limit_itself_is_fine() -> None:
    longest = "navigate to the car near the tree".ljust(MAX_LENGTH)
    assert parse(longest).goal.label == "Car"
    error = error_of(longest + " ")
    assert isinstance(error, CommandTooLongError)
    assert f"the limit is {MAX_LENGTH}" in str(error)
    assert len(str(error)) < 100


def test_errors_far_into_a_long_text_show_a_window_with_the_caret_in_place() -> None:
    text = "navigate to the car " + " and ".join(f"near tree{i}" for i in range(60)) + " near"
    error = error_of(text)
    _, shown, caret = str(error).split("\n")
    assert len(shown) < 90
    assert shown.rstrip("…").endswith("tree59 near")
    assert caret.index("^") == len(shown.rstrip("…")) - len("near")


def test_every_tbs_error_is_a_user_error_with_structured_attributes() -> None:
    error = error_of("navigate to the car behnid the tree")
    assert isinstance(error, UserError)
    assert (error.text, error.column, error.suggestion) == (
        "navigate to the car behnid the tree",
        21,
        "behind",
    )
    assert str(error).startswith(error.summary)


def test_non_text_is_a_programming_error() -> None:
    with pytest.raises(TypeError):
        parse(b"navigate to car")  # type: ignore[arg-type]
