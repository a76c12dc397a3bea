"""The benchmarks of ``fconcepts bench``, shipped inside the package (so that the command runs
from any installation).

Each ``bench_*.py`` module offers ``run(quick: bool) -> list[dict]`` returning records
``{"name", "value", "unit", "params"}``. Figures are best compared as the ratios the benchmarks
report against a baseline measured in the same command; the measured figures are kept in the
repository's ``benchmarks/RESULTS.md``.
"""
