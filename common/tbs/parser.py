"""The TBS parser: text → :class:`~common.tbs.ast.Command`, with errors a person can act on."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from importlib import resources
from typing import Any

from lark import Lark, Token, Transformer
from lark.exceptions import UnexpectedInput, UnexpectedToken
from lark.lexer import Lexer

from common.labels import canonical_label, label_words
from common.tbs.ast import (
    MAX_CONSTRAINT_DEPTH,
    And,
    Command,
    Constraint,
    Goal,
    Leaf,
    Not,
    Or,
    PathConstraint,
)
from common.tbs.errors import TbsError, TbsSyntaxError, describe_expected
from common.tbs.lexer import tokenize
from common.tbs.synonyms import KEYWORD_KINDS, phrases_starting_with, suggest

__all__ = ["is_search", "parse"]

# --- what the grammar's rules build, before the path/goal rules of docs/tbs.md apply ----------

_PAIR_WORDS = frozenset({"two", "both", "2"})
"""Words before a plural that say "two of them" after "between"; not part of the label."""


@dataclass(frozen=True)
class _Noun:
    label: str
    words: tuple[str, ...] = ()
    column: int = 0


@dataclass(frozen=True)
class _Expr:
    constraint: Constraint
    column: int
    depth: int


@dataclass(frozen=True)
class _Clause:
    expr: _Expr
    that: bool

    @property
    def leaf(self) -> Leaf | None:
        constraint = self.expr.constraint
        return constraint if isinstance(constraint, Leaf) else None


@dataclass(frozen=True)
class _ToGoal:
    noun: _Noun
    clause: _Clause | None


@dataclass(frozen=True)
class _Route:
    clauses: tuple[_Clause, ...]
    to_goal: _ToGoal | None


@dataclass(frozen=True)
class _Subject:
    noun: _Noun | None = None
    mode: str | None = None
    route: _Route | None = None
    noun_constraints: _Expr | None = None  # "search for the car that is near the tree"
    direct: bool = False  # "from" or a mode says the noun is the direct object


class _Build(Transformer):
    """Turns each grammar rule into the structures above, during the LALR parse (no tree is kept)."""

    def noun(self, children: list[Any]) -> _Noun:
        _, *words = children
        first = words[0]
        if first.type == "QUOTED":
            return _Noun(_label(first, str(first)), (), first.column)
        return _Noun(_label(first, " ".join(words)), tuple(words), first.column)

    def leaf(self, children: list[Any]) -> _Expr:
        relation, noun = children
        return _Expr(Leaf(str(relation), noun.label), relation.column, 1)  # type: ignore[arg-type]

    def between_two(self, children: list[Any]) -> _Expr:
        keyword, first, _, second = children
        return _Expr(Leaf("between", first.label, second.label), keyword.column, 1)

    def between_one(self, children: list[Any]) -> _Expr:
        # "between the two buildings", "between both cars", "between the books": one label twice.
        keyword, noun = children
        words = noun.words
        if len(words) > 1 and str(words[0]).lower() in _PAIR_WORDS:
            noun = _Noun(_label(words[1], " ".join(words[1:])), words[1:], words[1].column)
        return _Expr(Leaf("between", noun.label, noun.label), keyword.column, 1)

    def not_(self, children: list[Any]) -> _Expr:
        keyword, arg = children
        return _Expr(Not(arg.constraint), keyword.column, arg.depth + 1)

    def and_(self, children: list[Any]) -> _Expr:
        left, _, right = children
        return _Expr(And(left.constraint, right.constraint), left.column, max(left.depth, right.depth) + 1)

    def or_(self, children: list[Any]) -> _Expr:
        left, _, right = children
        return _Expr(Or(left.constraint, right.constraint), left.column, max(left.depth, right.depth) + 1)

    def group(self, children: list[Any]) -> _Expr:
        opening, inner, _ = children
        return _Expr(inner.constraint, opening.column, inner.depth)

    def clause(self, children: list[Any]) -> _Clause:
        that, expr = children
        return _Clause(expr, that is not None)

    def to_goal(self, children: list[Any]) -> _ToGoal:
        _, noun, clause = children
        return _ToGoal(noun, clause)

    def chain(self, children: list[Any]) -> _Route:
        first, *clauses, to_goal = children
        return _Route((_Clause(first, False), *clauses), to_goal)

    def goal_only(self, children: list[Any]) -> _Route:
        return _Route((), children[0])

    def mode_tail(self, children: list[Any]) -> _Subject:
        mode, route = children
        return _Subject(mode=str(mode), route=route, direct=route is not None)

    def from_tail(self, children: list[Any]) -> _Subject:
        return _Subject(route=children[1], direct=True)

    def that_tail(self, children: list[Any]) -> _Subject:
        return _Subject(noun_constraints=children[1])

    def route_tail(self, children: list[Any]) -> _Subject:
        return _Subject(route=children[0])

    def with_noun(self, children: list[Any]) -> _Subject:
        _, noun, tail = children
        tail = tail or _Subject()
        return _Subject(noun, tail.mode, tail.route, tail.noun_constraints, tail.direct)

    def mode_noun(self, children: list[Any]) -> _Subject:
        mode, _, noun, tail = children
        tail = tail or _Subject()
        return _Subject(noun, str(mode), tail.route, tail.noun_constraints, tail.direct)

    def without_noun(self, children: list[Any]) -> _Subject:
        mode, route = children
        return _Subject(mode=None if mode is None else str(mode), route=route)

    def start(self, children: list[Any]) -> tuple[Token, _Subject]:
        action, subject, _ = children
        return action, subject


def _label(token: Token, name: str) -> str:
    try:
        return canonical_label(name)
    except ValueError:
        # Only a quoted name can lack letters and digits: '""' or '"--"'.
        raise _LabelError(token) from None


class _LabelError(Exception):
    """A quoted name with no letter or digit; turned into a TbsSyntaxError where the text is known."""

    def __init__(self, token: Token) -> None:
        super().__init__(str(token))
        self.token = token


class _Tokens(Lexer):
    """Hands lark the tokens of :func:`common.tbs.lexer.tokenize`, which already did the lexing."""

    def __init__(self, lexer_conf: Any) -> None:
        pass

    def lex(self, data: list[Token]) -> Any:  # type: ignore[override]
        return iter(data)


@cache
def _lark() -> Lark:
    """The LALR parser with the building transformer inlined; built once per process."""
    grammar = (resources.files(__package__) / "grammar.lark").read_text(encoding="utf-8")
    return Lark(grammar, parser="lalr", lexer=_Tokens, transformer=_Build(), maybe_placeholders=True)


# --- which phrase is the path and which the goal (docs/tbs.md) ---------------------------------


def _end_column(text: str) -> int:
    return len(text.rstrip()) + 1


def _side_by_side(text: str, clause: _Clause) -> TbsSyntaxError:
    return TbsSyntaxError.at(
        text,
        clause.expr.column,
        "two constraint lists side by side",
        expected=describe_expected({"AND", "OR"}),
    )


def _path_head(text: str, clause: _Clause) -> Leaf:
    leaf = clause.leaf
    if leaf is not None and leaf.other is not None:
        raise TbsSyntaxError.at(
            text,
            clause.expr.column,
            "'between' describes an object here, not a way or a place to go: name the object, as in "
            f"'go to the car between {_between_words(leaf)}'",
        )
    if leaf is None:
        raise TbsSyntaxError.at(
            text,
            clause.expr.column,
            "a path or a goal here is one relation and one object (as in 'around the building'), "
            "not a constraint list; constraints on it follow after 'that is'",
        )
    return leaf


def _between_words(leaf: Leaf) -> str:
    if leaf.label == leaf.other:
        return f"the two {label_words(leaf.label)}s"
    return f"the {label_words(leaf.label)} and the {label_words(str(leaf.other))}"


def _route_parts(text: str, route: _Route) -> tuple[PathConstraint | None, Goal]:
    """Split relation phrases into the path (ψ_p, T_p) and the goal (ψ_g, T_g)."""
    clauses = route.clauses
    if route.to_goal is not None:
        to_goal = route.to_goal
        goal = Goal(to_goal.noun.label, None if to_goal.clause is None else to_goal.clause.expr.constraint)
        if not clauses:
            return None, goal
        head = _path_head(text, clauses[0])
        if len(clauses) > 2:
            raise _side_by_side(text, clauses[2])
        own = clauses[1].expr.constraint if len(clauses) == 2 else None
        return PathConstraint(head.relation, head.label, own), goal
    head = _path_head(text, clauses[0])
    rest = clauses[1:]
    own = None
    if rest and rest[0].that:
        own, rest = rest[0].expr.constraint, rest[1:]
    if not rest:
        return None, Goal(head.label, own, head.relation)
    goal_leaf = rest[0].leaf
    if goal_leaf is None or rest[0].that:
        raise TbsSyntaxError.at(
            text,
            rest[0].expr.column,
            "after the path, the goal is 'to' and an object, or one relation and one object "
            "(as in 'behind the car')",
            expected=describe_expected({"TO", "REL"}),
        )
    if len(rest) > 2:
        raise _side_by_side(text, rest[2])
    goal_own = rest[1].expr.constraint if len(rest) == 2 else None
    return PathConstraint(head.relation, head.label, own), Goal(goal_leaf.label, goal_own, goal_leaf.relation)


def _command(text: str, action: Token, subject: _Subject) -> Command:
    noun, route = subject.noun, subject.route
    if route is not None and (noun is None or subject.direct or route.to_goal is not None):
        path, goal = _route_parts(text, route)
        direct = None if noun is None else noun.label
        return Command(str(action), goal, subject.mode, path, direct)  # type: ignore[arg-type]
    assert noun is not None  # the grammar gives a route whenever there is no noun
    # The noun right after the action is the goal, and what follows it are its constraints.
    constraints = subject.noun_constraints
    if route is not None:
        if len(route.clauses) > 1:
            raise _side_by_side(text, route.clauses[1])
        constraints = route.clauses[0].expr
    return Command(
        str(action),  # type: ignore[arg-type]
        Goal(noun.label, None if constraints is None else constraints.constraint),
        subject.mode,  # type: ignore[arg-type]
    )


def _check_depth(text: str, subject: _Subject) -> None:
    exprs = [subject.noun_constraints] if subject.noun_constraints is not None else []
    route = subject.route
    if route is not None:
        exprs += [clause.expr for clause in route.clauses]
        if route.to_goal is not None and route.to_goal.clause is not None:
            exprs.append(route.to_goal.clause.expr)
    for expr in exprs:
        if expr.depth > MAX_CONSTRAINT_DEPTH:
            raise TbsSyntaxError.at(
                text,
                expr.column,
                f"these constraints are nested {expr.depth} levels deep; the limit is {MAX_CONSTRAINT_DEPTH}",
            )


# --- errors in words ------------------------------------------------------------------------------


def _misspelt(text: str, token: Token, kinds: frozenset[str], *, strict: bool) -> TbsSyntaxError | None:
    found = suggest(str(token), kinds, strict=strict)
    if found is None:
        return None
    word, kind = found
    return TbsSyntaxError.at(
        text, token.column, f"unknown {kind} '{token}': did you mean '{word}'?", suggestion=word
    )


def _accepted(tokens: list[Token], index: int) -> frozenset[str]:
    # LALR merges look-aheads, so by the time a token fails the parser may have reduced past
    # what could have come there; the state just before that token knows exactly.
    interactive = _lark().parse_interactive(tokens[:index])
    interactive.exhaust_lexer()
    accepted = set(interactive.accepts())
    if index > 0 and tokens[index - 1].type == "WORD":
        accepted.discard("WORD")  # a name can always go on; saying so helps no one
    return frozenset(accepted)


def _syntax_error(text: str, tokens: list[Token], error: UnexpectedToken) -> TbsSyntaxError:
    token = error.token
    if token.type == "$END":
        index = len(tokens)
    else:  # tokens compare as strings, so find the failing one by its place, not by equality
        index = next(i for i, t in enumerate(tokens) if t.start_pos == token.start_pos)
    accepted = _accepted(tokens, index)
    expected = describe_expected(accepted)
    if token.type == "$END":
        return TbsSyntaxError.at(text, _end_column(text), "the command ends too early", expected=expected)
    wanted = accepted & KEYWORD_KINDS
    if token.type == "WORD" and wanted:
        misspelt = _misspelt(text, token, wanted, strict=False)
        if misspelt is not None:
            return misspelt
    # A misspelt keyword often parses as part of a name ("the car behnid the tree") until the
    # next keyword cannot follow; the words of that name are the suspects.
    before = index
    while before > 0 and tokens[before - 1].type == "WORD":
        before -= 1
    for suspect in tokens[before:index]:
        misspelt = _misspelt(text, suspect, KEYWORD_KINDS, strict=False)
        if misspelt is not None:
            return misspelt
    raw = text[token.start_pos : token.end_pos]
    if token.type == "STRAY":
        phrases = phrases_starting_with(raw.lower())
        if phrases:
            shown = " or ".join(f"'{phrase}'" for phrase in phrases[:3])
            return TbsSyntaxError.at(text, token.column, f"'{raw}' is only understood as part of {shown}")
    problem = f"unexpected '{raw}'"
    if "WORD" in accepted and token.type in KEYWORD_KINDS:
        problem += " (a keyword; to use it in an object's name, put the name in double quotes)"
    return TbsSyntaxError.at(text, token.column, problem, expected=expected)


def _lint_names(text: str, tokens: list[Token]) -> None:
    # Names are open, so a misspelt keyword can parse as part of one ("navigate quikly to the car"
    # makes "Quikly" a direct object). Refuse words that look like keywords where a name is
    # unlikely: the name right after the action, and any name of two words or more.
    start = 1
    while start < len(tokens) and tokens[start].type in {"FOR", "ARTICLE"}:
        start += 1
    index = 0
    while index < len(tokens):
        if tokens[index].type != "WORD":
            index += 1
            continue
        end = index
        while end < len(tokens) and tokens[end].type == "WORD":
            end += 1
        if index == start or end - index > 1:
            for token in tokens[index:end]:
                misspelt = _misspelt(text, token, KEYWORD_KINDS, strict=True)
                if misspelt is not None:
                    raise misspelt
        index = end


# --- everyday word order, put back in the grammar's order before parsing ---------------------------

_NOUN_START = frozenset({"ARTICLE", "WORD", "QUOTED"})
_KEEP_WORDS = frozenset({"stay", "keep"})
"""Words that say a path constraint as its own clause: "stay away from the cars and go to the tree"."""


def _retyped(token: Token, kind: str) -> Token:
    return Token.new_borrow_pos(kind, token.value, token)


def _between_and(tokens: list[Token]) -> list[Token]:
    """Call the "and" of "between the building and the wall" BAND, so LALR(1) tells it from the operator.

    It is the first "and" after "between" and one noun that a noun follows; an
    "and" that a relation follows ("between the cars and near the tree") is the operator.
    """
    tokens = list(tokens)
    for index, token in enumerate(tokens):
        if token.type != "BETWEEN":
            continue
        at = index + 1
        if at < len(tokens) and tokens[at].type == "ARTICLE":
            at += 1
        if at < len(tokens) and tokens[at].type == "QUOTED":
            at += 1
        else:
            while at < len(tokens) and tokens[at].type == "WORD":
                at += 1
        if (
            at + 1 < len(tokens)
            and at > index + 1
            and tokens[at].type == "AND"
            and tokens[at + 1].type in _NOUN_START
        ):
            tokens[at] = _retyped(tokens[at], "BAND")
    return tokens


def _keep_clause(text: str, tokens: list[Token]) -> list[Token]:
    """ "stay away from X and go to Y" and "go to Y and stay away from X" as "go away from X to Y"."""

    def is_keep(index: int) -> bool:
        return (
            index + 1 < len(tokens)
            and tokens[index].type == "WORD"
            and str(tokens[index]).lower() in _KEEP_WORDS
            and tokens[index + 1].type == "REL"
        )

    if is_keep(0):
        joint = next(
            (
                i
                for i in range(2, len(tokens) - 1)
                if tokens[i].type == "AND" and tokens[i + 1].type == "ACTION"
            ),
            None,
        )
        if joint is None:
            raise TbsSyntaxError.at(
                text,
                tokens[0].column,
                f"'{tokens[0]}' says how to go, but no action follows it; write the action first, as in "
                "'go away from the cars to the tree', or 'stay away from the cars and go to the tree'",
            )
        return [tokens[joint + 1], *tokens[1:joint], *tokens[joint + 2 :]]
    if tokens and tokens[0].type == "ACTION":
        joint = next(
            (i for i in range(2, len(tokens) - 1) if tokens[i].type == "AND" and is_keep(i + 1)), None
        )
        if joint is not None:
            return [tokens[0], *tokens[joint + 2 :], *tokens[1:joint]]
    return tokens


def _trailing_mode(tokens: list[Token]) -> tuple[list[Token], Token | None]:
    """A mode said last ("drive to the car quickly"), taken out to be put where the grammar has it."""
    end = len(tokens) - 1 if tokens and tokens[-1].type == "DOT" else len(tokens)
    if end < 3 or tokens[end - 1].type != "MODE":
        return tokens, None
    return [*tokens[: end - 1], *tokens[end:]], tokens[end - 1]


def _mode_first(text: str, tokens: list[Token], mode: Token | None) -> list[Token]:
    """The mode right after the action; two modes have no single meaning, and the error says so."""
    if mode is None:
        return tokens
    earlier = [t for t in tokens if t.type == "MODE"]
    if earlier:
        raise TbsSyntaxError.at(
            text,
            mode.column,
            f"two modes, '{earlier[0]}' and '{mode}'; a command has one: keep the one you mean, as in "
            f"'go {mode} to the car'",
        )
    return [tokens[0], mode, *tokens[1:]]


def parse(text: str) -> Command:
    """Parse TBS text into a :class:`~common.tbs.ast.Command`.

    Raises a :class:`~common.tbs.errors.TbsError` subclass (a
    :class:`~common.errors.UserError`) for anything that is not a command:
    empty, too long, control characters, or a syntax error with its column, what
    was expected and, for a misspelt keyword, a suggestion.
    """
    if not isinstance(text, str):
        raise TypeError(f"TBS text must be a str, not {type(text).__name__}")
    tokens, mode = _trailing_mode(tokenize(text))
    tokens = _between_and(_mode_first(text, _keep_clause(text, tokens), mode))
    try:
        action, subject = _lark().parse(tokens)
    except UnexpectedToken as error:
        raise _syntax_error(text, tokens, error) from None
    except _LabelError as error:
        raise TbsSyntaxError.at(text, error.token.column, "a quoted name needs a letter or a digit") from None
    except UnexpectedInput as error:  # not raised by LALR over a token list; kept as a safety net
        raise TbsSyntaxError.at(text, 1, f"not a command ({error.__class__.__name__})") from None
    _check_depth(text, subject)
    command = _command(text, action, subject)
    _lint_names(text, tokens)
    return command


def is_search(text: str) -> bool:
    """Whether ``text`` is a search command, whose answer comes only when the search ends (minutes, not
    seconds); text that does not parse is not."""
    try:
        return parse(text).action == "search"
    except TbsError:
        return False
