"""Options that several `explicable` commands take, spelled once.

Every command that can print machine-readable output takes `--json` as a parameter named
`json_output` of type `JsonOption`; what the JSON holds is in each command's own description.
"""

from __future__ import annotations

from typing import Annotated

import typer

JsonOption = Annotated[bool, typer.Option(
    "--json", help="Machine-readable JSON on stdout instead of text.")]
