"""Generation's defaults, in a module of their own so that the command line can show them in its
options without importing the compiled search (about half a second at start-up)."""

#: Default extra cost allowed above the explicable (or optimal) cost.
DEFAULT_MARGIN = 2
#: Scores within this of the best count as equally explicable; the cheaper plan wins.
DEFAULT_TOLERANCE = 0.01
#: Seconds of reconciliation search per problem unless a study or a form says otherwise.
DEFAULT_TIME_LIMIT = 60.0
