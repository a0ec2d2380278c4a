"""PDDL: parse domains and problems into immutable values, and print them back."""

from planner.pddl.model import Action, Atom, Domain, FunctionTerm, Literal, Parameter, Problem
from planner.pddl.parser import load_domain, load_problem, parse_domain, parse_problem

__all__ = [
    "Action", "Atom", "Domain", "FunctionTerm", "Literal", "Parameter", "Problem",
    "load_domain", "load_problem", "parse_domain", "parse_problem",
]
