"""Parse PDDL domains and problems into `planner.pddl.model` values, checking them strictly.

Why the project parses PDDL itself: users must be told the file, line and column of every fault,
syntactic or semantic. Of the maintained packages, `pddl` rejects upper-case keywords and
function-valued costs and accepts undefined predicates; `tarski` and `unified-planning` parse the
IPC files but report semantic faults without positions (and unified-planning brings ~250 MB);
Fast Downward's translator silently drops an action whose parameter has an undefined type.

Supported fragment: `:strips :typing :negative-preconditions :equality :action-costs` (costs as
numbers or as function values), constants, type inheritance, keywords in any case. Other features
are refused with `PDDLUnsupportedError` at the place they are used, in one sentence naming the
feature ("universal quantification ('forall') is not supported (effect of action 'a')"); the
requirements a domain declares are not what decides, its text is.

Where PDDL leaves room, the reader decides as Fast Downward's translator does, so that a domain
one planner accepts the other accepts too:
- a type declared under two parents (`area - object` ... `area crate - surface`, IPC storage) is a
  subtype of both (Fast Downward takes the transitive closure of every `child - parent` pair);
- `(either t1 t2)` is accepted as an argument type in `:predicates` only, as there;
- a predicate declaration may repeat a variable name (`(in ?obj ?obj)`, IPC logistics00): the
  names of a declaration bind nothing;
- a name ends at `?`: `(aircraft?a)` reads as `(aircraft ?a)` (see planner/pddl/sexpr.py).
"""

from __future__ import annotations

from pathlib import Path

from planner.errors import PDDLParseError, PDDLUnsupportedError, PDDLValidationError
from planner.pddl.model import (
    EQUALITY,
    OBJECT,
    TOTAL_COST,
    Action,
    Atom,
    Cost,
    Domain,
    FunctionDef,
    FunctionTerm,
    Literal,
    NumericFact,
    Parameter,
    Pos,
    PredicateDef,
    Problem,
    TypeDef,
    either_type,
    type_alternatives,
)
from planner.pddl.sexpr import SExpr, SList, Symbol, parse_sexprs

KNOWN_REQUIREMENTS = frozenset({
    ":strips", ":typing", ":negative-preconditions", ":equality", ":action-costs",
    ":disjunctive-preconditions", ":existential-preconditions", ":universal-preconditions",
    ":quantified-preconditions", ":conditional-effects", ":adl", ":derived-predicates",
    ":numeric-fluents", ":fluents", ":object-fluents", ":durative-actions", ":timed-initial-literals",
    ":preferences", ":constraints", ":domain-axioms", ":action-expansions", ":open-world",
    ":true-negation", ":ucpop", ":foreach-expansions", ":dag-expansions", ":subgoal-through-axioms",
    ":safety-constraints", ":expression-evaluation", ":time", ":duration-inequalities",
    ":continuous-effects", ":non-deterministic", ":probabilistic-effects",
})
# Each is the subject of "... is not supported", so each is singular.
UNSUPPORTED_FORMULAS = {
    "or": "disjunction ('or')",
    "imply": "implication ('imply')",
    "exists": "existential quantification ('exists')",
    "forall": "universal quantification ('forall')",
    "when": "a conditional effect ('when')",
    "either": "an 'either' type",
}
NUMERIC_COMPARISONS = frozenset({"<", "<=", ">", ">="})
UNSUPPORTED_SECTIONS = {
    ":derived": "a derived predicate (':derived')",
    ":durative-action": "a durative action (':durative-action')",
    ":constraints": "a constraint section (':constraints')",
    ":process": "a PDDL+ process (':process')",
    ":event": "a PDDL+ event (':event')",
}
SUPPORTED = ("supported: STRIPS actions with typing, negative preconditions, equality and "
             "action costs")


class _Reader:
    """Shared helpers of the domain and problem readers: positions and error raising."""

    def __init__(self, filename: str) -> None:
        self.filename = filename

    def pos(self, node: SExpr) -> Pos:
        return Pos(self.filename, node.line, node.column)

    def parse_error(self, node: SExpr, message: str) -> PDDLParseError:
        return PDDLParseError(message, self.filename, node.line, node.column)

    def invalid(self, node: SExpr, message: str) -> PDDLValidationError:
        return PDDLValidationError(message, self.filename, node.line, node.column)

    def unsupported(self, node: SExpr, message: str) -> PDDLUnsupportedError:
        return PDDLUnsupportedError(message, self.filename, node.line, node.column)

    def expect_list(self, node: SExpr, what: str) -> SList:
        if not isinstance(node, SList):
            raise self.parse_error(node, f"expected {what} in parentheses, found '{node.text}'")
        return node

    def expect_symbol(self, node: SExpr, what: str) -> Symbol:
        if not isinstance(node, Symbol):
            raise self.parse_error(node, f"expected {what}, found a parenthesised list")
        return node

    def expect_name(self, node: SExpr, what: str) -> Symbol:
        sym = self.expect_symbol(node, what)
        if sym.text.startswith("?") or sym.text.startswith(":") or sym.text == "-":
            raise self.parse_error(sym, f"expected {what}, found '{sym.text}'")
        return sym

    def header(self, top: list[SExpr], kind: str) -> tuple[SList, str, tuple[SExpr, ...]]:
        """Check `(define (kind name) ...)` and return the define list, the name and sections."""
        if not top:
            raise PDDLParseError(f"empty file: expected '(define ({kind} ...) ...)'", self.filename, 1, 1)
        if len(top) > 1:
            raise self.parse_error(top[1], "unexpected text after the closing ')' of 'define'")
        define = self.expect_list(top[0], f"'(define ({kind} ...) ...)'")
        if define.head() != "define":
            raise self.parse_error(define, f"expected '(define ({kind} ...) ...)'")
        if len(define.items) < 2:
            raise self.parse_error(define, f"'define' needs a '({kind} NAME)' header")
        head = self.expect_list(define.items[1], f"'({kind} NAME)'")
        if head.head() != kind or len(head.items) != 2:
            other = "problem" if kind == "domain" else "domain"
            if head.head() == other:
                raise self.parse_error(head, f"this is a {other} file, expected a {kind} file")
            raise self.parse_error(head, f"expected '({kind} NAME)'")
        name = self.expect_name(head.items[1], f"a {kind} name").text
        sections = define.items[2:]
        for s in sections:
            sec = self.expect_list(s, "a section such as '(:init ...)'")
            if not sec.items or not isinstance(sec.items[0], Symbol) or not sec.items[0].text.startswith(":"):
                raise self.parse_error(sec, "expected a section keyword such as ':action' or ':init'")
        return define, name, sections

    def typed_list(self, items: tuple[SExpr, ...], what: str, variables: bool,
                   either_allowed: bool = False) -> list[tuple[Symbol, Symbol | None]]:
        """Read `a b - t c` into (name, type-symbol-or-None) pairs, in order.

        With `either_allowed`, `- (either t1 t2)` gives a type symbol whose text is
        `either_type((t1, t2))`, positioned at the `(either`.
        """
        result: list[tuple[Symbol, Symbol | None]] = []
        pending: list[Symbol] = []
        i = 0
        while i < len(items):
            node = items[i]
            if isinstance(node, Symbol) and node.text == "-":
                if i + 1 >= len(items):
                    raise self.parse_error(node, f"'-' must be followed by a type in the {what}")
                type_node = items[i + 1]
                if isinstance(type_node, SList):
                    if type_node.head() != "either":
                        raise self.parse_error(type_node, f"expected a type name after '-' in the {what}")
                    if not either_allowed:
                        raise self.unsupported(type_node, f"an 'either' type is not supported in the {what}; "
                                                          "only predicate declarations may use one")
                    alternatives = [self.expect_name(t, "a type name in '(either ...)'") for t in type_node.items[1:]]
                    if not alternatives:
                        raise self.parse_error(type_node, f"'(either)' names no type in the {what}")
                    type_node = Symbol(either_type(tuple(t.text for t in alternatives)),
                                       type_node.line, type_node.column)
                if not pending:
                    raise self.parse_error(node, f"'-' with no names before it in the {what}")
                result.extend((p, type_node) for p in pending)
                pending = []
                i += 2
                continue
            sym = self.expect_symbol(node, f"a name in the {what}")
            if variables and not sym.text.startswith("?"):
                raise self.parse_error(sym, f"expected a variable such as '?x' in the {what}, found '{sym.text}'")
            if not variables and (sym.text.startswith("?") or sym.text.startswith(":")):
                raise self.parse_error(sym, f"expected a name in the {what}, found '{sym.text}'")
            pending.append(sym)
            i += 1
        result.extend((p, None) for p in pending)
        return result


class _DomainReader(_Reader):
    def read(self, text: str) -> Domain:
        _, name, sections = self.header(parse_sexprs(text, self.filename), "domain")
        self.requirements: list[str] = []
        self.types: dict[str, list[str]] = {}
        self.type_pos: dict[str, Symbol] = {}
        self.constants: dict[str, Parameter] = {}
        self.predicates: dict[str, PredicateDef] = {}
        self.functions: dict[str, FunctionDef] = {}
        actions: dict[str, Action] = {}
        seen: set[str] = set()
        order = [":requirements", ":types", ":constants", ":predicates", ":functions"]
        for s in sections:
            sec = s  # checked by header()
            assert isinstance(sec, SList)
            key = sec.items[0].text  # type: ignore[union-attr]
            if key in order:
                if key in seen:
                    raise self.invalid(sec, f"section '{key}' appears twice")
                seen.add(key)
            if key == ":requirements":
                self._requirements(sec)
            elif key == ":types":
                self._types(sec)
            elif key == ":constants":
                self._constants(sec)
            elif key == ":predicates":
                self._predicates(sec)
            elif key == ":functions":
                self._functions(sec)
            elif key == ":action":
                action = self._action(sec)
                if action.name in actions:
                    raise self.invalid(sec.items[1], f"action '{action.name}' is defined twice")
                actions[action.name] = action
            elif key in UNSUPPORTED_SECTIONS:
                raise self.unsupported(sec, f"{UNSUPPORTED_SECTIONS[key]} is not supported ({SUPPORTED})")
            else:
                raise self.parse_error(sec, f"unknown domain section '{key}'")
        return Domain(
            name=name,
            requirements=tuple(self.requirements),
            types=tuple(TypeDef(t, p) for t, parents in self.types.items() for p in parents),
            constants=tuple(self.constants.values()),
            predicates=tuple(self.predicates.values()),
            functions=tuple(self.functions.values()),
            actions=tuple(actions.values()),
            source=self.filename,
        )

    def _requirements(self, sec: SList) -> None:
        for node in sec.items[1:]:
            sym = self.expect_symbol(node, "a requirement such as ':strips'")
            if sym.text not in KNOWN_REQUIREMENTS:
                raise self.invalid(sym, f"unknown requirement '{sym.text}'")
            if sym.text not in self.requirements:
                self.requirements.append(sym.text)

    def _types(self, sec: SList) -> None:
        """Read `:types`; a type declared again under another parent gains that parent too.

        This is Fast Downward's reading (every `child - parent` pair is an edge of the type
        hierarchy), needed by the IPC storage domain; repeating a pair changes nothing.
        """
        declared = self.typed_list(sec.items[1:], ":types section", variables=False)
        for sym, parent in declared:
            if sym.text == OBJECT:
                continue
            parents = self.types.setdefault(sym.text, [])
            ptext = parent.text if parent else OBJECT
            if ptext not in parents:
                parents.append(ptext)
            self.type_pos.setdefault(sym.text, sym)
        # A type named only as a parent is implicitly declared, as every IPC planner reads it.
        for sym, parent in declared:
            if parent is not None and parent.text != OBJECT and parent.text not in self.types:
                self.types[parent.text] = [OBJECT]
                self.type_pos[parent.text] = parent
        for t in self.types:
            self._check_acyclic(t, [t])

    def _check_acyclic(self, t: str, path: list[str]) -> None:
        for p in self.types[path[-1]]:
            if p == t:
                raise self.invalid(self.type_pos[t], f"type '{t}' is its own ancestor (cyclic :types)")
            if p != OBJECT and p not in path:
                self._check_acyclic(t, [*path, p])

    def check_type(self, sym: Symbol | None) -> str:
        if sym is None:
            return OBJECT
        for t in type_alternatives(sym.text):
            if t != OBJECT and t not in self.types:
                raise self.invalid(sym, f"unknown type '{t}'")
        return sym.text

    def _constants(self, sec: SList) -> None:
        for sym, tsym in self.typed_list(sec.items[1:], ":constants section", variables=False):
            if sym.text in self.constants:
                raise self.invalid(sym, f"constant '{sym.text}' is declared twice")
            self.constants[sym.text] = Parameter(sym.text, self.check_type(tsym), self.pos(sym))

    def _signature(self, node: SExpr, what: str) -> tuple[Symbol, tuple[Parameter, ...]]:
        """A predicate or function declaration. Its variable names bind nothing, so a repeated
        name (`(in ?obj ?obj)`, IPC logistics00) is harmless and accepted, as Fast Downward does;
        `(either ...)` argument types are accepted for predicates, as there."""
        lst = self.expect_list(node, f"a {what} declaration such as '(name ?x - type)'")
        if not lst.items:
            raise self.parse_error(lst, f"empty {what} declaration")
        name = self.expect_name(lst.items[0], f"a {what} name")
        params = self._parameters(lst.items[1:], f"{what} '{name.text}'", declaration=True,
                                  either_allowed=what == "predicate")
        return name, params

    def _parameters(self, items: tuple[SExpr, ...], what: str, declaration: bool = False,
                    either_allowed: bool = False) -> tuple[Parameter, ...]:
        params: list[Parameter] = []
        for sym, tsym in self.typed_list(items, f"parameters of {what}", variables=True,
                                         either_allowed=either_allowed):
            if not declaration and any(p.name == sym.text for p in params):
                raise self.invalid(sym, f"parameter '{sym.text}' appears twice in {what}")
            params.append(Parameter(sym.text, self.check_type(tsym), self.pos(sym)))
        return tuple(params)

    def _predicates(self, sec: SList) -> None:
        for node in sec.items[1:]:
            name, params = self._signature(node, "predicate")
            if name.text in self.predicates:
                raise self.invalid(name, f"predicate '{name.text}' is declared twice")
            self.predicates[name.text] = PredicateDef(name.text, params)

    def _functions(self, sec: SList) -> None:
        items = sec.items[1:]
        i = 0
        while i < len(items):
            node = items[i]
            if isinstance(node, Symbol) and node.text == "-":
                if i + 1 >= len(items) or not isinstance(items[i + 1], Symbol):
                    raise self.parse_error(node, "'-' must be followed by a function type such as 'number'")
                ftype = items[i + 1]
                assert isinstance(ftype, Symbol)
                if ftype.text != "number":
                    raise self.unsupported(ftype, f"function type '{ftype.text}' is not supported (only 'number')")
                i += 2
                continue
            name, params = self._signature(node, "function")
            if name.text in self.functions:
                raise self.invalid(name, f"function '{name.text}' is declared twice")
            self.functions[name.text] = FunctionDef(name.text, params)
            i += 1

    def _action(self, sec: SList) -> Action:
        if len(sec.items) < 2:
            raise self.parse_error(sec, "':action' needs a name")
        name = self.expect_name(sec.items[1], "an action name")
        fields: dict[str, SExpr] = {}
        rest = sec.items[2:]
        if len(rest) % 2:
            raise self.parse_error(rest[-1] if rest else sec, f"action '{name.text}': every keyword "
                                   "(':parameters', ':precondition', ':effect') needs a value")
        for key, value in zip(rest[::2], rest[1::2]):
            ksym = self.expect_symbol(key, "':parameters', ':precondition' or ':effect'")
            if ksym.text not in (":parameters", ":precondition", ":effect"):
                raise self.parse_error(ksym, f"unknown action keyword '{ksym.text}' in action '{name.text}'")
            if ksym.text in fields:
                raise self.invalid(ksym, f"'{ksym.text}' appears twice in action '{name.text}'")
            fields[ksym.text] = value
        params: tuple[Parameter, ...] = ()
        if ":parameters" in fields:
            plist = self.expect_list(fields[":parameters"], "a parameter list")
            params = self._parameters(plist.items, f"action '{name.text}'")
        scope = {p.name: p.type for p in params}
        where = f"action '{name.text}'"
        pre: tuple[Literal, ...] = ()
        if ":precondition" in fields:
            pre = tuple(self._conjunction(fields[":precondition"], scope, where, "precondition"))
        adds: list[Atom] = []
        dels: list[Atom] = []
        cost: Cost | None = None
        if ":effect" in fields:
            cost = self._effects(fields[":effect"], scope, where, adds, dels)
        return Action(name.text, params, pre, tuple(adds), tuple(dels), cost, self.pos(name))

    def _conjunction(self, node: SExpr, scope: dict[str, str], where: str, what: str) -> list[Literal]:
        lst = self.expect_list(node, f"a {what}")
        if not lst.items:
            return []
        head = lst.head()
        if head == "and":
            out: list[Literal] = []
            for item in lst.items[1:]:
                out.extend(self._conjunction(item, scope, where, what))
            return out
        return [self._literal(lst, scope, where, what)]

    def _literal(self, lst: SList, scope: dict[str, str], where: str, what: str) -> Literal:
        head = lst.head()
        if head == "not":
            if len(lst.items) != 2:
                raise self.parse_error(lst, f"'not' takes exactly one atom in the {what} of {where}")
            inner = self.expect_list(lst.items[1], "an atom after 'not'")
            self._refuse_formula(inner, where, what)
            if inner.head() in ("and", "not"):
                raise self.unsupported(inner, f"a negated formula ('not' around '{inner.head()}') is not "
                                              f"supported ({what} of {where}); only an atom can be negated")
            return Literal(self.atom(inner, scope, where), positive=False)
        self._refuse_formula(lst, where, what)
        return Literal(self.atom(lst, scope, where), positive=True)

    def _refuse_formula(self, lst: SList, where: str, what: str) -> None:
        """Refuse a formula outside the fragment, naming it, before it is read as an atom."""
        head = lst.head()
        if head in UNSUPPORTED_FORMULAS:
            raise self.unsupported(lst, f"{UNSUPPORTED_FORMULAS[head]} is not supported ({what} of {where})")
        if head in NUMERIC_COMPARISONS or (head == EQUALITY and any(isinstance(a, SList) for a in lst.items[1:])):
            raise self.unsupported(lst, f"a numeric condition ('{head}') is not supported ({what} of {where}); "
                                        "numeric functions may only give action costs")

    def atom(self, lst: SList, scope: dict[str, str], where: str) -> Atom:
        """Check an atom against the declared predicates, arity and the variables in scope."""
        if not lst.items:
            raise self.parse_error(lst, f"empty atom '()' in {where}")
        pred = self.expect_name(lst.items[0], "a predicate name")
        args = [self.expect_symbol(a, f"an argument of '{pred.text}'") for a in lst.items[1:]]
        for a in args:
            self.check_term(a, scope, where)
        if pred.text == EQUALITY:
            if len(args) != 2:
                raise self.invalid(pred, f"'=' takes 2 arguments, got {len(args)} in {where}")
        else:
            decl = self.predicates.get(pred.text)
            if decl is None:
                raise self.invalid(pred, f"undefined predicate '{pred.text}' in {where}")
            if len(decl.parameters) != len(args):
                raise self.invalid(pred, f"predicate '{pred.text}' takes {len(decl.parameters)} "
                                         f"argument(s), got {len(args)} in {where}")
        return Atom(pred.text, tuple(a.text for a in args), self.pos(lst))

    def check_term(self, sym: Symbol, scope: dict[str, str], where: str) -> None:
        if sym.text.startswith("?"):
            if sym.text not in scope:
                raise self.invalid(sym, f"undefined variable '{sym.text}' in {where}")
        elif sym.text not in self.constants:
            raise self.invalid(sym, f"undefined constant '{sym.text}' in {where} "
                                    "(objects of a problem cannot appear in the domain)")

    def _effects(self, node: SExpr, scope: dict[str, str], where: str,
                 adds: list[Atom], dels: list[Atom]) -> Cost | None:
        lst = self.expect_list(node, "an effect")
        if not lst.items:
            return None
        head = lst.head()
        if head == "and":
            cost: Cost | None = None
            for item in lst.items[1:]:
                c = self._effects(item, scope, where, adds, dels)
                if c is not None:
                    if cost is not None:
                        raise self.invalid(item, f"{where} increases total-cost twice")
                    cost = c
            return cost
        if head == "increase":
            return self._cost(lst, scope, where)
        if head in ("decrease", "assign", "scale-up", "scale-down"):
            raise self.unsupported(lst, f"a numeric effect ('{head}') is not supported in {where}; "
                                        "only (increase (total-cost) ...)")
        lit = self._literal(lst, scope, where, "effect")
        if lit.atom.predicate == EQUALITY:
            raise self.invalid(lst, f"'=' cannot be an effect in {where}")
        (adds if lit.positive else dels).append(lit.atom)
        return None

    def _cost(self, lst: SList, scope: dict[str, str], where: str) -> Cost:
        if len(lst.items) != 3:
            raise self.parse_error(lst, f"'increase' takes a function and an amount in {where}")
        target = self.expect_list(lst.items[1], "'(total-cost)'")
        if target.head() != TOTAL_COST or len(target.items) != 1:
            raise self.unsupported(target, f"a numeric fluent ('{target.head()}') is not supported in {where}; "
                                           "only (total-cost) can be increased")
        if TOTAL_COST not in self.functions:
            raise self.invalid(target, f"{where} increases (total-cost) but ':functions' does not declare it")
        amount = lst.items[2]
        if isinstance(amount, Symbol):
            value = _number(amount.text)
            if value is None:
                raise self.parse_error(amount, f"expected a number or a function term as the cost in {where}")
            if value < 0:
                raise self.invalid(amount, f"negative action cost {amount.text} in {where}")
            return value
        fname = self.expect_name(amount.items[0], "a function name") if amount.items else None
        if fname is None:
            raise self.parse_error(amount, f"empty cost term in {where}")
        decl = self.functions.get(fname.text)
        if decl is None:
            raise self.invalid(fname, f"undefined function '{fname.text}' in {where}")
        args = [self.expect_symbol(a, f"an argument of '{fname.text}'") for a in amount.items[1:]]
        if len(args) != len(decl.parameters):
            raise self.invalid(fname, f"function '{fname.text}' takes {len(decl.parameters)} argument(s), "
                                      f"got {len(args)} in {where}")
        for a in args:
            self.check_term(a, scope, where)
        return FunctionTerm(fname.text, tuple(a.text for a in args), self.pos(amount))


def _number(text: str) -> int | None:
    """Integer action costs (IPC); a float with no fraction is accepted as an integer."""
    try:
        return int(text)
    except ValueError:
        try:
            f = float(text)
        except ValueError:
            return None
        return int(f) if f.is_integer() else None


class _ProblemReader(_Reader):
    def __init__(self, filename: str, domain: Domain) -> None:
        super().__init__(filename)
        self.domain = domain
        self.types = domain.type_parents()

    def read(self, text: str) -> Problem:
        _, name, sections = self.header(parse_sexprs(text, self.filename), "problem")
        domain_name: str | None = None
        objects: dict[str, Parameter] = {}
        init: list[Atom] = []
        numeric: list[NumericFact] = []
        goal: list[Literal] = []
        metric: str | None = None
        seen: set[str] = set()
        for s in sections:
            assert isinstance(s, SList)
            key = s.items[0].text  # type: ignore[union-attr]
            if key in seen:
                raise self.invalid(s, f"section '{key}' appears twice")
            seen.add(key)
            if key == ":domain":
                if len(s.items) != 2:
                    raise self.parse_error(s, "expected '(:domain NAME)'")
                dsym = self.expect_name(s.items[1], "a domain name")
                if dsym.text != self.domain.name:
                    raise self.invalid(dsym, f"problem is for domain '{dsym.text}', "
                                             f"but the domain is '{self.domain.name}'")
                domain_name = dsym.text
            elif key == ":requirements":
                continue
            elif key == ":objects":
                for sym, tsym in self.typed_list(s.items[1:], ":objects section", variables=False):
                    if sym.text in objects:
                        raise self.invalid(sym, f"object '{sym.text}' is declared twice")
                    otype = OBJECT if tsym is None else tsym.text
                    if otype != OBJECT and otype not in self.types:
                        raise self.invalid(tsym, f"unknown type '{otype}'")  # type: ignore[arg-type]
                    objects[sym.text] = Parameter(sym.text, otype, self.pos(sym))
            elif key == ":init":
                self.objects = {**{c.name: c for c in self.domain.constants}, **objects}
                for node in s.items[1:]:
                    self._init_fact(node, init, numeric)
            elif key == ":goal":
                self.objects = {**{c.name: c for c in self.domain.constants}, **objects}
                if len(s.items) != 2:
                    raise self.parse_error(s, "expected '(:goal FORMULA)'")
                goal = self._goal(s.items[1])
            elif key == ":metric":
                metric = self._metric(s)
            else:
                raise self.parse_error(s, f"unknown problem section '{key}'")
        if domain_name is None:
            raise PDDLValidationError("problem has no '(:domain NAME)' section", self.filename, 1, 1)
        if ":goal" not in seen:
            raise PDDLValidationError("problem has no '(:goal ...)' section", self.filename, 1, 1)
        return Problem(name, domain_name, tuple(objects.values()), tuple(dict.fromkeys(init)),
                       tuple(numeric), tuple(goal), metric, self.filename)

    def _ground_atom(self, lst: SList, where: str) -> Atom:
        if not lst.items:
            raise self.parse_error(lst, f"empty atom '()' in {where}")
        pred = self.expect_name(lst.items[0], "a predicate name")
        args = [self.expect_symbol(a, f"an argument of '{pred.text}'") for a in lst.items[1:]]
        for a in args:
            if a.text.startswith("?"):
                raise self.invalid(a, f"variable '{a.text}' in {where}; only objects can appear here")
            if a.text not in self.objects:
                raise self.invalid(a, f"undefined object '{a.text}' in {where}")
        if pred.text == EQUALITY:
            if len(args) != 2:
                raise self.invalid(pred, f"'=' takes 2 arguments, got {len(args)} in {where}")
            return Atom(pred.text, tuple(a.text for a in args), self.pos(lst))
        decl = self.domain.predicate(pred.text)
        if decl is None:
            raise self.invalid(pred, f"undefined predicate '{pred.text}' in {where}")
        if len(decl.parameters) != len(args):
            raise self.invalid(pred, f"predicate '{pred.text}' takes {len(decl.parameters)} argument(s), "
                                     f"got {len(args)} in {where}")
        for a, p in zip(args, decl.parameters):
            if not any(is_subtype(self.objects[a.text].type, t, self.types) for t in type_alternatives(p.type)):
                raise self.invalid(a, f"object '{a.text}' of type '{self.objects[a.text].type}' cannot be "
                                      f"argument {p.name} of '{pred.text}', which takes '{p.type}'")
        return Atom(pred.text, tuple(a.text for a in args), self.pos(lst))

    def _init_fact(self, node: SExpr, init: list[Atom], numeric: list[NumericFact]) -> None:
        lst = self.expect_list(node, "an initial fact such as '(at a b)'")
        head = lst.head()
        if head == "=" and len(lst.items) == 3 and isinstance(lst.items[1], SList):
            term = lst.items[1]
            fname = self.expect_name(term.items[0], "a function name") if term.items else None
            if fname is None:
                raise self.parse_error(term, "empty function term in :init")
            decl = next((f for f in self.domain.functions if f.name == fname.text), None)
            if decl is None:
                raise self.invalid(fname, f"undefined function '{fname.text}' in :init")
            args = [self.expect_symbol(a, "an object") for a in term.items[1:]]
            if len(args) != len(decl.parameters):
                raise self.invalid(fname, f"function '{fname.text}' takes {len(decl.parameters)} argument(s), "
                                          f"got {len(args)} in :init")
            for a in args:
                if a.text not in self.objects:
                    raise self.invalid(a, f"undefined object '{a.text}' in :init")
            value_node = self.expect_symbol(lst.items[2], "a number")
            value = _number(value_node.text)
            if value is None:
                raise self.parse_error(value_node, f"expected an integer value, found '{value_node.text}'")
            numeric.append(NumericFact(FunctionTerm(fname.text, tuple(a.text for a in args)), value))
            return
        if head == "not":
            raise self.invalid(lst, "negative facts cannot appear in :init (closed world: omit the atom)")
        if head == "at" and self.domain.predicate("at") is None and len(lst.items) == 3:
            raise self.unsupported(lst, "a timed initial literal ('at') is not supported in :init")
        init.append(self._ground_atom(lst, ":init"))

    def _goal(self, node: SExpr) -> list[Literal]:
        lst = self.expect_list(node, "a goal formula")
        if not lst.items:
            return []
        head = lst.head()
        if head == "and":
            out: list[Literal] = []
            for item in lst.items[1:]:
                out.extend(self._goal(item))
            return out
        if head == "not":
            if len(lst.items) != 2:
                raise self.parse_error(lst, "'not' takes exactly one atom in the goal")
            inner = self.expect_list(lst.items[1], "an atom")
            if inner.head() in UNSUPPORTED_FORMULAS:
                raise self.unsupported(inner, f"{UNSUPPORTED_FORMULAS[inner.head()]} is not supported in the goal")
            if inner.head() in ("and", "not"):
                raise self.unsupported(inner, f"a negated formula ('not' around '{inner.head()}') is not "
                                              "supported in the goal; only an atom can be negated")
            return [Literal(self._ground_atom(inner, ":goal"), False)]
        if head in UNSUPPORTED_FORMULAS:
            raise self.unsupported(lst, f"{UNSUPPORTED_FORMULAS[head]} is not supported in the goal")
        if head in NUMERIC_COMPARISONS or (head == EQUALITY and any(isinstance(a, SList) for a in lst.items[1:])):
            raise self.unsupported(lst, f"a numeric condition ('{head}') is not supported in the goal")
        return [Literal(self._ground_atom(lst, ":goal"), True)]

    def _metric(self, sec: SList) -> str:
        if len(sec.items) != 3:
            raise self.parse_error(sec, "expected '(:metric minimize (total-cost))'")
        direction = self.expect_symbol(sec.items[1], "'minimize'")
        target = sec.items[2]
        if direction.text != "minimize" or not isinstance(target, SList) or target.head() != TOTAL_COST:
            raise self.unsupported(sec, "only '(:metric minimize (total-cost))' is supported")
        return "minimize (total-cost)"


def is_subtype(sub: str, sup: str, parents: dict[str, tuple[str, ...]]) -> bool:
    """True when type `sub` is `sup` or one of its descendants (through any of its parents)."""
    return sup == OBJECT or sup in ancestors(sub, parents)


def ancestors(t: str, parents: dict[str, tuple[str, ...]]) -> set[str]:
    """`t` and every type above it, `object` included (a type may have several parents)."""
    seen = {t, OBJECT}
    stack = [t]
    while stack:
        for p in parents.get(stack.pop(), ()):
            if p not in seen:
                seen.add(p)
                stack.append(p)
    return seen


def parse_domain(text: str, filename: str = "<domain>") -> Domain:
    """Parse and check a domain; raises `PDDLError` naming file, line and column."""
    return _DomainReader(filename).read(text)


def parse_problem(text: str, filename: str, domain: Domain) -> Problem:
    """Parse a problem and check it against `domain`; raises `PDDLError` with its position."""
    return _ProblemReader(filename, domain).read(text)


def _read(path: str | Path) -> tuple[str, str]:
    p = Path(path)
    try:
        return p.read_text(encoding="utf-8"), str(path)
    except FileNotFoundError:
        raise PDDLParseError("no such file", str(path), 0, 0) from None
    except UnicodeDecodeError as exc:
        raise PDDLParseError(f"not UTF-8 text ({exc.reason})", str(path), 1, 1) from None
    except OSError as exc:
        raise PDDLParseError(f"cannot read file: {exc.strerror}", str(path), 0, 0) from None


def load_domain(path: str | Path) -> Domain:
    text, name = _read(path)
    return parse_domain(text, name)


def load_problem(path: str | Path, domain: Domain) -> Problem:
    text, name = _read(path)
    return parse_problem(text, name, domain)
