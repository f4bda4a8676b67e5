"""dsest.reports: figures (matplotlib, Agg), tables and the HTML page of dsest report."""

__all__: list[str] = []
