"""dsest.cli: the click commands. Each parses, calls one job function, maps errors to exits.

Modules here import only click and dsest's light modules (none of which loads numpy) at
module level, so that ``dsest --help`` is fast; the heavy packages (numpy, pyarrow, polars,
scipy, matplotlib) load inside commands, each such import saying which it loads.
"""
